"""Adam, as ``torch.optim.Adam`` computes it (no weight decay, no AMSGrad), in a few tensor ops.

The stages optimise a few hundred small tensors for a few hundred steps. ``torch.optim``
loads its compiler machinery on first use (about 1.5 s of every cold run on a CPU); this
class gives the same updates to the last bit without it.
"""
from __future__ import annotations

import math
from typing import Iterable, Sequence

import torch


class Adam:
    """``Adam(groups, lr=None, betas=(0.9, 0.999), eps=1e-8)``.

    ``groups``: tensors, or dicts ``{"params": [tensors], "lr": float}`` as torch's optimisers
    take them (a group without ``lr`` uses ``lr``). ``zero_grad()`` then ``step()`` after each
    backward pass, as with ``torch.optim``.
    """

    def __init__(self, groups: Iterable, lr: float | None = None, betas: Sequence[float] = (0.9, 0.999),
                 eps: float = 1e-8):
        groups = list(groups)
        if groups and not isinstance(groups[0], dict):
            groups = [{"params": groups}]
        self.groups = []
        for group in groups:
            rate = group.get("lr", lr)
            if rate is None:
                raise ValueError("Adam needs a learning rate for every group")
            params = list(group["params"])
            self.groups.append({"params": params, "lr": float(rate),
                                "m": [torch.zeros_like(p) for p in params],
                                "v": [torch.zeros_like(p) for p in params]})
        self.beta1, self.beta2 = float(betas[0]), float(betas[1])
        self.eps = float(eps)
        self.steps = 0

    def zero_grad(self) -> None:
        for group in self.groups:
            for p in group["params"]:
                p.grad = None

    @torch.no_grad()
    def step(self) -> None:
        self.steps += 1
        correction1 = 1.0 - self.beta1 ** self.steps
        root_correction2 = math.sqrt(1.0 - self.beta2 ** self.steps)
        for group in self.groups:
            chosen = [k for k, p in enumerate(group["params"]) if p.grad is not None]
            if not chosen:
                continue
            params = [group["params"][k] for k in chosen]
            grads = [p.grad for p in params]
            m = [group["m"][k] for k in chosen]
            v = [group["v"][k] for k in chosen]
            # The _foreach_ forms run the same kernels over the whole list in one call.
            torch._foreach_lerp_(m, grads, 1.0 - self.beta1)
            torch._foreach_mul_(v, self.beta2)
            torch._foreach_addcmul_(v, grads, grads, value=1.0 - self.beta2)
            denominator = torch._foreach_sqrt(v)
            torch._foreach_div_(denominator, root_correction2)
            torch._foreach_add_(denominator, self.eps)
            torch._foreach_addcdiv_(params, m, denominator, value=-group["lr"] / correction1)
