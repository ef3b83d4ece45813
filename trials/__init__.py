"""Trial protocols: the configuration contract, the episode loops, and train-then-evaluate for every environment."""
