"""Evaluate the scripted pursuer on a small Table 2 grid and print the table beside the paper's numbers.

python examples/evaluate_scripted.py [--episodes 10] [--workers 1]
"""

import argparse

if __name__ == "__main__":  # the guard matters when workers > 1 (they are spawned processes)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10, help="seeded episodes per cell (default 10)")
    parser.add_argument("--workers", type=int, default=1, help="processes, one cell each (default 1)")
    args = parser.parse_args()
    from mmots.eval import Grid, Protocol, evaluate_grid, table2_markdown  # after --help: it answers at once

    # seeded episodes per cell, the paper's Fig. 6 starts with 5 m of jitter, the `avoid` evader.
    protocol = Protocol(
        episodes=args.episodes, seed=0, start="fig6", start_jitter_m=5.0, evader="avoid", max_steps=1000
    )
    grid = Grid(capture_distances_m=(6.0, 8.0), n_pursuers=(2, 4), protocol=protocol)
    result = evaluate_grid("scripted", grid, workers=args.workers)
    print(table2_markdown(result.rows(), title="scripted pursuer, success rate (%)"))
    for cell in result.cells:
        m = cell.metrics
        print(
            f"{cell.capture_distance_m:g} m x {cell.n_pursuers}: time to capture {m.mean_time_to_capture_s:.1f} s, "
            f"collision rate {100 * m.collision_rate:.0f} %, timeouts {100 * m.timeout_rate:.0f} %"
        )
