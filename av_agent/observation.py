"""The observation vector's layout: the one list of its fields, in order.

The env (`sumo_net.task`) fills a vector in this order and the agent's networks read it, so
both take the names from here. It lives in `av_agent` because the agent may import nothing
of the project, while the env may import this torch-free module.

====  ===========  ====  ===========================================================
idx   name         unit  meaning
====  ===========  ====  ===========================================================
0     av_pos       m     the AV front's signed distance to the conflict point (< 0: before)
1     human_pos    m     the same for the human car
2     av_speed     m/s   AV speed
3     human_speed  m/s   human speed (negative while reversing)
4     time         s     elapsed trial time
5     av_done      0/1   the AV reached the end of its route
6     human_done   0/1   the human reached the end of its route
7     crashed      0/1   the two cars collided
8     happy        0/1   the music's mood pool: 1 happy, 0 sad (music-aware model only)
====  ===========  ====  ===========================================================
"""

from __future__ import annotations

OBSERVATION: tuple[str, ...] = ("av_pos", "human_pos", "av_speed", "human_speed", "time",
                                "av_done", "human_done", "crashed", "happy")
OBS_SIZE = len(OBSERVATION)
# The music flag comes last, so the music-unaware model's input is the vector's first part.
MUSIC = OBSERVATION.index("happy")
UNAWARE_INPUTS = MUSIC
