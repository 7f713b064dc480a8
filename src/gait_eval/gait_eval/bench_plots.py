#!/usr/bin/env python3
"""The plots of `make bench` (runs in .bench-venv, which has matplotlib; no ROS).

    .bench-venv/bin/python src/gait_eval/gait_eval/bench_plots.py PLOT_DATA.json OUT_DIR

PLOT_DATA.json is written by ``gait_eval.bench`` (measured series only; null = no value). Prints
``matplotlib=VERSION`` and then the name of every PNG written to OUT_DIR.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

STYLE = {
    'ground truth': dict(color='black', lw=2.0, ls='-'),
    'ours (key-frame)': dict(color='tab:blue', lw=1.6),
    'per-frame fit': dict(color='tab:green', lw=1.0, alpha=0.8),
    'MediaPipe': dict(color='tab:orange', lw=1.0, marker='.', ms=3, alpha=0.85),
    'normative prior (our phase)': dict(color='tab:gray', lw=1.2, ls='--'),
}
JOINTS = (('l_p_hip', 'left hip'), ('r_p_hip', 'right hip'), ('l_knee', 'left knee'), ('r_knee', 'right knee'))


def arr(v) -> np.ndarray:
    return np.array([np.nan if x is None else x for x in v], float)


def trajectories(data: dict, out: Path) -> str | None:
    items = data['trajectories']
    if not items:
        return None
    fig, axes = plt.subplots(len(items), 1, figsize=(11, 3.1 * len(items)), squeeze=False)
    for ax, t in zip(axes[:, 0], items, strict=True):
        ax.plot(t['frames'], t['y'], color='tab:blue', lw=1.3, label='head/shoulder trajectory')
        ax.invert_yaxis()
        ax.set_ylabel('row (px, stabilised)')
        first = True
        for k in t['truth']:
            ax.axvline(k, color='black', ls='--', lw=1.2, label=t['truth_label'] if first else None)
            first = False
        first = True
        for k in t['ours']:
            ax.axvline(k, color='tab:blue', lw=2.2, alpha=0.55, label='key frames (ours)' if first else None)
            first = False
        if 'ankle_sep' in t:
            ax2 = ax.twinx()
            ax2.plot(np.arange(len(t['ankle_sep'])), arr(t['ankle_sep']), color='tab:orange', lw=0.9, alpha=0.7,
                     label='MediaPipe ankle separation')
            ax2.set_ylabel('ankle separation (px)', color='tab:orange')
            first = True
            for k in t.get('mediapipe', []):
                ax2.axvline(k, color='tab:orange', ls=':', lw=1.8, label='key frames (MediaPipe)' if first else None)
                first = False
            h1, l1 = ax.get_legend_handles_labels()
            h2, l2 = ax2.get_legend_handles_labels()
            ax.legend(h1 + h2, l1 + l2, loc='upper right', fontsize=7, ncol=3)
        else:
            ax.legend(loc='upper right', fontsize=7, ncol=3)
        ax.set_title(t['name'])
        ax.set_xlabel('frame')
        ax.grid(alpha=0.3)
    fig.tight_layout()
    name = 'trajectory_keyframes.png'
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def joint_curves(item: dict, out: Path) -> str:
    fig, axes = plt.subplots(2, 2, figsize=(12, 6.5), sharex=True)
    frames = np.array(item['frames'])
    for ax, (key, title) in zip(axes.ravel(), JOINTS, strict=True):
        for label, series in item['series'].items():
            ax.plot(frames, arr(series[key]), label=label, **STYLE.get(label, {}))
        for k in item['key_frames']:
            ax.axvline(k, color='tab:blue', lw=0.8, alpha=0.3)
        ax.set_title(title)
        ax.set_ylabel('deg')
        ax.grid(alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel('frame (faint lines: our key frames)')
    axes[0, 0].legend(fontsize=7, loc='best')
    fig.suptitle(f'{item["name"]}: sagittal hip (thigh from vertical, + forward) and knee flexion')
    fig.tight_layout()
    name = f'joint_curves_{item["key"]}.png'
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def rqi(data: dict, out: Path) -> str | None:
    items = data['rqi']
    if not items:
        return None
    fig, axes = plt.subplots(len(items), 1, figsize=(11, 2.6 * len(items)), squeeze=False)
    colors = {'key-frame': 'tab:blue', 'per-frame': 'tab:green'}
    for ax, it in zip(axes[:, 0], items, strict=True):
        for label, pts in it['series'].items():
            if pts:
                p = np.array(pts, float)
                ax.plot(p[:, 0], p[:, 1], label=f'{label} (mean {np.nanmean(p[:, 1]):.3f})',
                        color=colors.get(label), lw=1.3)
        for j, k in enumerate(it['key_frames']):
            ax.axvline(k, color='tab:red', lw=0.9, ls=':', alpha=0.6, label='our key frames' if j == 0 else None)
        ax.set_ylim(0, 1)
        ax.set_ylabel('RQI')
        ax.set_title(it['name'])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc='lower right')
    axes[-1, 0].set_xlabel('frame')
    fig.tight_layout()
    name = 'rqi.png'
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def latency(data: dict, out: Path) -> str | None:
    items = [x for x in data['latency'] if x['all']]
    if not items:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    colors = {'chain': 'tab:blue', 'relay:chain': 'tab:green', 'relay:image': 'tab:purple'}
    for ax, paced in zip(axes, (True, False), strict=True):
        sel = [x for x in items if x['paced'] == paced]
        allv = np.concatenate([np.asarray(x['all'], float) for x in sel]) if sel else np.array([1.0])
        lo, hi = max(0.1, np.nanmin(allv) * 0.8), max(1.0, np.nanmax(allv) * 1.2)
        bins = np.geomspace(lo, hi, 50)
        for x in sel:
            v = np.asarray(x['at_once'] if x['kind'] == 'chain' else x['all'], float)
            if v.size:
                ax.hist(v, bins=bins, histtype='step', lw=1.6, color=colors.get(x['kind']),
                        label=f'{x["name"]}{" (at once)" if x["kind"] == "chain" else ""}: p95 {np.percentile(v, 95):.1f} ms')
            if x['kind'] == 'chain' and len(x['all']) > len(x['at_once']):
                ax.hist(np.asarray(x['all'], float), bins=bins, histtype='step', lw=1.0, ls='--',
                        color=colors['chain'], label=f'{x["name"]} (all, incl. held)')
        ax.set_xscale('log')
        ax.axvline(30, color='red', lw=1, ls=':', label='30 ms target')
        ax.set_xlabel('image published -> JointState received (ms)')
        ax.set_ylabel('frames')
        ax.set_title('paced at the bag rate' if paced else 'unpaced (as fast as it goes)')
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    name = 'latency_hist.png'
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def latency_timeline(data: dict, out: Path) -> str | None:
    items = [x for x in data['latency'] if x.get('series')]
    if not items:
        return None
    fig, ax = plt.subplots(figsize=(12, 4.2))
    colors = {'chain': ('tab:blue', 'tab:cyan', 'navy'), 'relay:chain': ('tab:green', 'lime'),
              'relay:image': ('tab:purple', 'violet')}
    used: dict[str, int] = {}
    for x in items:
        k = used.get(x['kind'], 0)
        used[x['kind']] = k + 1
        p = np.array(x['series'], float)
        c = colors.get(x['kind'], ('gray',))[min(k, len(colors.get(x['kind'], ('gray',))) - 1)]
        ax.plot(p[:, 0], p[:, 1], '.-', ms=3, lw=0.8, color=c, label=x['name'])
    ax.axhline(30, color='red', lw=1, ls=':', label='30 ms target')
    ax.set_yscale('log')
    ax.set_xlabel('image (in the order played)')
    ax.set_ylabel('image published -> JointState received (ms)')
    ax.set_title('Latency per frame over the run')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    name = 'latency_timeline.png'
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def scaling(data: dict, out: Path) -> str | None:
    sc = data['scaling']
    if not sc.get('length') and not sc.get('resolution'):
        return None
    stages = ('tracker', 'keyframes', 'fitter', 'other')
    colors = ('tab:cyan', 'tab:olive', 'tab:blue', 'tab:gray')
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for ax, key, title in ((axes[0], 'length', 'sequence length'), (axes[1], 'resolution', 'image size')):
        items = sc.get(key, [])
        x = np.arange(len(items))
        bottom = np.zeros(len(items))
        for st, c in zip(stages, colors, strict=True):
            v = np.array([max(0.0, it['ms'][st] or 0.0) for it in items])
            ax.bar(x, v, bottom=bottom, color=c, label=st)
            bottom += v
        for xi, b in zip(x, bottom, strict=True):
            ax.text(xi, b, f'{b:.0f}', ha='center', va='bottom', fontsize=8)
        ax.set_xticks(x, [it['label'] for it in items], fontsize=8, rotation=10)
        ax.set_ylabel('CPU ms per frame')
        ax.set_title(f'CPU per frame by stage vs {title}')
        ax.grid(alpha=0.3, axis='y')
        ax.legend(fontsize=8)
    fig.tight_layout()
    name = 'scaling.png'
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    return name


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    data = json.loads(Path(argv[0]).read_text())
    out = Path(argv[1])
    out.mkdir(parents=True, exist_ok=True)
    print(f'matplotlib={matplotlib.__version__}')
    written = [trajectories(data, out)]
    written += [joint_curves(it, out) for it in data['joints']]
    written += [rqi(data, out), latency(data, out), latency_timeline(data, out), scaling(data, out)]
    for w in written:
        if w:
            print(w)
    return 0


if __name__ == '__main__':
    sys.exit(main())
