"""Real arms: a robot's own client library as a plant of the run loop (``hqp.sim.plant``)."""
