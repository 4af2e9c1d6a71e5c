"""The dataset card: a ``README.md`` written into every dataset directory, generated from its manifest."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from mmots.data.schema import describe_features

_OBS_NAMES = [f"lidar_{k:02d} (m)" for k in range(24)] + [
    "target distance (m)",
    "min lidar (m)",
    "heading (rad)",
    "bearing to target (rad)",
]


def _fmt(x: Any, digits: int = 1) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}f}"
    return str(x)


def _group_table(groups: Mapping[str, Mapping[str, Any]], label: str) -> list[str]:
    lines = [
        f"| {label} | rows | steps | return mean ± std | return min .. max | mean length | captures/row | "
        "rows with a capture | collision rate |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for key, g in groups.items():
        r = g["return"]
        lines.append(
            f"| {key} | {g['rows']} | {g['steps']} | {_fmt(r['mean'])} ± {_fmt(r['std'])} | "
            f"{_fmt(r['min'])} .. {_fmt(r['max'])} | {_fmt(g['mean_length'])} | {_fmt(g['captures_per_row'], 2)} | "
            f"{_fmt(100 * g['capture_fraction'])} % | {_fmt(100 * g['collision_rate'])} % |"
        )
    return lines


def render_card(manifest: Mapping[str, Any]) -> str:
    """Markdown text of the card: what the dataset is, how it was made, its schema with units and statistics."""
    st = manifest.get("statistics", {})
    cfg = manifest.get("config", {})
    lines = [
        "# mmots offline dataset",
        "",
        "Trajectories of multi-UAV pursuit-evasion episodes, one row per (episode, UAV): the trajectories tau_i",
        "of eq. (19) of the MMOTS paper (states, actions, rewards and returns-to-go), for offline RL (stage 2,",
        "a Decision Transformer per UAV). Made by `mmots.data` (schema version "
        f"{manifest.get('schema_version')}).",
        "",
        "## Summary",
        "",
        f"- episodes: {manifest.get('episodes')}, rows: {manifest.get('rows')}, steps (sum of row lengths): "
        f"{manifest.get('steps')}, joint env steps: {manifest.get('joint_steps')}, pursuer steps: "
        f"{st.get('pursuer_steps')}",
        f"- mode: `{cfg.get('mode')}`, tiers: {', '.join(cfg.get('tiers', []))}, base seed: {cfg.get('seed')}",
        f"- highest pursuer episode return (`max_return`): {_fmt(manifest.get('max_return'))}",
        f"- content SHA-256 (canonical rows, not the `datasets` fingerprint): `{manifest.get('content_sha256')}`",
        f"- bytes on disk (Arrow files + metadata): {manifest.get('bytes')}",
        "",
        "## How it was made",
        "",
        "Seeded episodes rolled out with `mmots.rollout.run_episodes` (the same loop evaluation uses); every",
        "episode's reset seed is stored in the `seed` column, so each row can be replayed. Command:",
        "",
        "```",
        str(
            manifest.get("command")
            or "(a library call: mmots.data.collect.collect_to_disk; see config in manifest.json)"
        ),
        "```",
        "",
        "Generating policies (file SHA-256s are in `manifest.json`):",
        "",
    ]
    for tier, p in (manifest.get("policies") or {}).items():
        sel = p.get("selected") or {}
        why = ", ".join(f"{k} {v}" for k, v in sel.items())
        lines.append(
            f"- `{tier}`: `{p.get('spec')}` ({len(p.get('files', {}))} files{'; ' + why if why else ''})"
        )
    lines += [
        "",
        "Tiers: `expert` = the stage-1 best policies (`best/`, the highest total training reward); `medium` = the",
        "snapshot of the same run whose training total reward (mean of 5 episodes) is nearest half the best;",
        "`random` = uniform random actions. Every tier flies the same seeded episodes.",
    ]
    env = cfg.get("env", {})
    lines += [
        "",
        "Environment configuration:",
        "",
        "```json",
        json.dumps(env, indent=1, sort_keys=True),
        "```",
        "",
        "## Schema",
        "",
        describe_features(),
        "",
        'Stage 2 trains on `role == "pursuer"` rows; `obs_mean`/`obs_std` in `manifest.json` are over pursuer steps.',
        "",
        "## Statistics",
        "",
        *_group_table(st.get("by_role", {}), "role"),
        "",
        "Pursuers by tier:",
        "",
        *_group_table(st.get("by_tier", {}), "tier"),
        "",
    ]
    if st.get("obs_mean") is not None:
        lines += [
            "Observation mean / std over pursuer steps:",
            "",
            "| feature | mean | std |",
            "| --- | --- | --- |",
        ]
        for name, m, s in zip(_OBS_NAMES, st["obs_mean"], st["obs_std"]):
            lines.append(f"| {name} | {m:.3f} | {s:.3f} |")
        lines.append("")
    lines += [
        "## Loading",
        "",
        "```python",
        "from mmots.data import load_dataset, select_rows",
        "ds = load_dataset(PATH)   # datasets.Dataset, numpy format; integrity checks run on load",
        "pursuers = select_rows(ds, role='pursuer')",
        "```",
        "",
        "`datasets.load_from_disk(PATH)` also works but skips the checks.",
        "",
        "Versions: " + ", ".join(f"{k} {v}" for k, v in (manifest.get("versions") or {}).items()),
        "",
    ]
    return "\n".join(lines)
