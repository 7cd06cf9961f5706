"""The contract and the math every layer speaks: errors, schema building blocks, linear algebra,
the solver contract.
"""
