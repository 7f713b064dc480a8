"""Synthetic video of a textured "walker" with a bobbing head, for the tracker tests (test helper only).

World = stabilised reference coordinates (those of frame 0). A world point ``p`` appears in frame ``t``
at ``p - pan(t)``, so the true homography frame -> reference is a translation by ``+pan(t)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np


def texture(shape: tuple[int, int], rng: np.random.Generator, *, blur: float = 1.5, lo: int = 30,
            hi: int = 225) -> np.ndarray:
    """Random blob texture (float32 in [lo, hi]) with plenty of corners."""
    t = rng.uniform(0, 1, shape).astype(np.float32)
    t = cv2.GaussianBlur(t, (0, 0), blur)
    t = (t - t.min()) / max(1e-6, float(t.max() - t.min()))
    return (lo + (hi - lo) * t).astype(np.float32)


@dataclass
class Walker:
    """Parameters of the synthetic sequence (pixels, frames)."""

    n_frames: int = 90
    size: tuple[int, int] = (240, 320)  # (H, W)
    half_period: float = 12.0  # frames between key frames (bob period)
    amp: float = 3.0  # bob amplitude (px)
    t0: float = 4.0  # a key frame (head lowest = image y max)
    vx: float = 1.5  # walking speed (px/frame); negative = to the left
    x0: float | None = None  # body centre at t = 0 (world)
    y_top: float = 60.0  # head top at the bob's mean (world)
    pan: tuple[float, float] = (0.0, 0.0)  # camera pan (px/frame): image content moves by -pan
    noise: float = 1.0  # image noise std (gray levels)
    carried: bool = False  # a textured bag at hip height that does not bob
    legs: bool = True
    seed: int = 0
    present: tuple[int, int] | None = None  # frames [a, b) in which the person exists
    body_w: int = 40
    body_h: int = 110
    extra: dict = field(default_factory=dict)

    def bob(self, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return self.amp * np.cos(2 * np.pi * (t - self.t0) / self.half_period)

    def key_frames(self) -> np.ndarray:
        k = np.arange(-1, self.n_frames / self.half_period + 1)
        f = np.round(self.t0 + k * self.half_period)
        return f[(f >= 0) & (f < self.n_frames)]

    def peaks(self) -> np.ndarray:
        k = np.arange(-1, self.n_frames / self.half_period + 1)
        f = np.round(self.t0 + (k + 0.5) * self.half_period)
        return f[(f >= 0) & (f < self.n_frames)]

    def pan_at(self, t: int) -> np.ndarray:
        return np.array(self.pan, dtype=float) * t


def _paste(canvas: np.ndarray, alpha_canvas: np.ndarray, sprite: np.ndarray, alpha: np.ndarray,
           tx: float, ty: float) -> None:
    """Composite ``sprite`` (with ``alpha``) at subpixel offset (tx, ty) of its top-left corner."""
    h, w = canvas.shape
    M = np.array([[1.0, 0.0, tx], [0.0, 1.0, ty]])
    s = cv2.warpAffine(sprite, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    a = cv2.warpAffine(alpha, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    canvas *= 1.0 - a
    canvas += a * s
    np.maximum(alpha_canvas, a, out=alpha_canvas)


def render(cfg: Walker) -> tuple[list[np.ndarray], list[np.ndarray], dict]:
    """Frames (uint8), masks (bool) and the truth of a synthetic walk.

    Returns
    -------
    frames, masks : lists of (H, W) arrays
    truth : dict with ``head_y`` (world y of the head top per frame), ``H`` (true frame -> reference
        homographies), ``present`` (bool per frame).
    """
    rng = np.random.default_rng(cfg.seed)
    H, W = cfg.size
    n = cfg.n_frames
    margin = int(max(abs(cfg.pan[0]), abs(cfg.pan[1])) * n) + 40
    bg = texture((H + 2 * margin, W + 2 * margin), rng, blur=2.0, lo=60, hi=200)
    bw, bh = cfg.body_w, cfg.body_h
    torso_h = int(bh * 0.55)
    body = texture((torso_h, bw), rng, blur=1.2, lo=10, hi=250)
    body_a = np.ones_like(body)
    head = texture((24, 24), rng, blur=1.0, lo=10, hi=250)
    yy, xx = np.mgrid[:24, :24]
    head_a = (((xx - 11.5) ** 2 + (yy - 11.5) ** 2) <= 11.5**2).astype(np.float32)
    leg_h = bh - torso_h - 24
    leg = texture((leg_h, 12), rng, blur=1.0, lo=10, hi=250)
    leg_a = np.ones_like(leg)
    bag = texture((26, 22), rng, blur=1.0, lo=10, hi=250)
    bag_a = np.ones_like(bag)
    x0 = cfg.x0 if cfg.x0 is not None else (W * 0.25 if cfg.vx >= 0 else W * 0.75)
    frames, masks, head_y, Hs, present = [], [], [], [], []
    for t in range(n):
        pan = cfg.pan_at(t)
        M = np.array([[1.0, 0.0, -(margin + pan[0])], [0.0, 1.0, -(margin + pan[1])]])
        img = cv2.warpAffine(bg, M, (W, H), flags=cv2.INTER_LINEAR)
        alpha = np.zeros((H, W), np.float32)
        here = cfg.present is None or cfg.present[0] <= t < cfg.present[1]
        cx = x0 + cfg.vx * t - pan[0]
        top = cfg.y_top + float(cfg.bob(t)) - pan[1]
        if here:
            if cfg.legs:
                swing = 8.0 * np.sin(2 * np.pi * (t - cfg.t0) / (2 * cfg.half_period))
                for side in (-1, 1):
                    _paste(img, alpha, leg, leg_a, cx - 6 + side * swing, top + 24 + torso_h - 2)
            _paste(img, alpha, body, body_a, cx - bw / 2, top + 22)
            _paste(img, alpha, head, head_a, cx - 12, top)
            if cfg.carried:
                _paste(img, alpha, bag, bag_a, cx + bw / 2 - 2, cfg.y_top + 70 - pan[1])
        img = img + rng.normal(0, cfg.noise, img.shape).astype(np.float32)
        frames.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
        masks.append(alpha > 0.5)
        head_y.append(cfg.y_top + float(cfg.bob(t)))
        Hs.append(np.array([[1.0, 0.0, pan[0]], [0.0, 1.0, pan[1]], [0.0, 0.0, 1.0]]))
        present.append(here)
    return frames, masks, {'head_y': np.array(head_y), 'H': Hs, 'present': np.array(present)}
