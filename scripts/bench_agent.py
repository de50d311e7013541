"""Benchmark the DQN learner against the plain PyTorch reference (see av_agent/bench.py).

    python scripts/bench_agent.py [--quick] [--target q|mc|td]

The last line printed is one JSON object: target, us_per_step, plain_us_per_step, speedup,
participant_train_s.
"""

from av_agent.bench import main

if __name__ == "__main__":
    main()
