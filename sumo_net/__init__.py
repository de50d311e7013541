"""The SUMO side: the crossing network, network specs, the libsumo world and the gym env."""
