"""The DQN autonomous vehicle: Q-networks, whole-trial replay memory, targets, learners."""
