"""A stand-in encoder for testing the plug-in path (``module:factory``)."""

import numpy as np


class _Fake:
    dim = 8

    def encode(self, texts):
        out = np.zeros((len(texts), 8), dtype=np.float32)
        for i, t in enumerate(texts):
            out[i, len(t) % 8] = 1.0
        return out


def make():
    return _Fake()
