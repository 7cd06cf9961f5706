"""Plants and the run loop: the MuJoCo plant, the fieldbus model, the loop, its log and summary."""
