"""Where the learning tests' bars come from: each LEARNING row's greedy landing curve over several
seeds, and its worst seed's rise after the test's epochs (and a few more).

    python tests/learning_curves.py dqn-single --seeds 5 --extra 6
"""

import argparse

import numpy as np

from test_algos import LEARNING, landing_curve, learner, learning_start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("algos", nargs="+", choices=[row[0] for row in LEARNING])
    parser.add_argument("--seeds", type=int, default=5, help="agents, trained together in one vmapped run")
    parser.add_argument("--extra", type=int, default=6, help="epochs past the test's")
    args = parser.parse_args()
    for algo, setting, _, epochs, decay, rise in LEARNING:
        if algo not in args.algos:
            continue
        trainer, eval_env = learner(algo, setting, decay)
        curves = np.asarray(landing_curve(trainer, eval_env, epochs + args.extra, num_seeds=args.seeds))
        rises = np.maximum.accumulate(curves[:, 1:], axis=1) - learning_start(algo, curves)[:, None]  # best so far
        print(f"{algo} ({setting}): the test asserts a rise over {rise} after {epochs} epochs (the best of its agents)")
        for epoch in range(rises.shape[1]):
            mark = "  <- the test's epochs" if epoch + 1 == epochs else ""
            print(f"  epoch {epoch + 1:2d}: worst seed's rise {rises[:, epoch].min():.3f}, every seed's "
                  + " ".join(f"{r:.3f}" for r in rises[:, epoch]) + mark)


if __name__ == "__main__":
    main()
