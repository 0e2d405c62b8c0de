"""Stable sub-seeds: every random decision draws from its own generator.

A generator is keyed by (dataset seed, sample index, purpose) through SHA-256, so sample i's
position does not depend on how many samples came before it, on which worker renders it, or on
whether another random stage was added later. Nothing here touches numpy's global RNG.
"""

from __future__ import annotations

import hashlib
import secrets

import numpy as np

# Purposes in use; a new random stage gets a new name rather than sharing a stream.
POSITION = "position"
ROTATION = "rotation"
TRAJECTORY = "trajectory"
SPLITS = "splits"
SUBSET = "subset"
RIG_ERROR = "rig_error"
SCENE = "scene"
RECEIVER = "receiver"


def sub_seed(seed: int, index: int, purpose: str) -> int:
    """A 128-bit integer from the hash of (seed, index, purpose)."""
    key = f"stereo_lightning/{int(seed)}/{int(index)}/{purpose}".encode()
    return int.from_bytes(hashlib.sha256(key).digest()[:16], "little")


def generator(seed: int, index: int, purpose: str) -> np.random.Generator:
    return np.random.Generator(np.random.PCG64(sub_seed(seed, index, purpose)))


def draw_dataset_seed() -> int:
    """A fresh seed for a config that names none; the caller records it in the card."""
    return secrets.randbits(63)
