"""The SUMO side: the crossing network, network specs, the libsumo world and the gym env.

Importing this package registers the gymnasium environment `moodcross/Crossing-v0`
(idempotently, so worker processes can `gymnasium.make` it too).
"""

import gymnasium

ENV_ID = "moodcross/Crossing-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="sumo_net.env:CrossingEnv")
