"""Common machinery of the baselines: the x' = [q, qdot, qddot, u] input view, the FDN-compatible output, the loss.

Every baseline takes the pipeline's z-scored input ``x`` (B, L, 5n) = ``[dq, qdot, qddot, u, q0]`` (exactly what FDN
gets), builds ``x' = [q, qdot, qddot, u]`` (B, L, 4n) with :class:`AbsoluteInputs`, and returns an
:class:`~estimator.models.fdn.FDNOutput` in normalised output units so that the Forecaster, the evaluator and the
streaming estimator treat it like FDN:

* deterministic models: ``trend`` = the prediction, ``mu = logvar = 0`` (like FDN w/o ResHead);
* Gaussian models (PatchTST-Gaussian, GPR): ``trend = 0`` (i.e. the training mean after unscaling), ``mu`` = the
  full-band mean, ``logvar`` = the log predictive variance (like FDN w/o TrdHead);
* point / sequence-to-point models estimate W_t and hold it over the T horizon steps (the delayed zero-order hold
  the paper scores them with, digest §5.2), so horizon index ``t_d - 1`` of window t is W_hat_t.

``training_loss(batch)`` is the authors' objective of each family: MSE on W_t (point, seq2point), MSE on the
T-step wrench (seq2seq), Gaussian NLL on the T-step wrench (PatchTST-Gaussian), the negative ELBO (GPR).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor, nn

from estimator.models.baselines.config import BaselineConfig
from estimator.models.fdn import FDNOutput
from estimator.models.init import initialize_params

__all__ = ["AbsoluteInputs", "BaselineModel", "absolute_position_stats", "authors_init"]


def absolute_position_stats(episodes: Sequence, min_std: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Mean and unbiased std (n,) of absolute joint positions ``q = dq + q0`` pooled over training episodes (rad).

    ``episodes``: prepared :class:`~estimator.data.EpisodeArrays` (x (N, 5n) physical units).
    """
    total, s1, s2 = 0, None, None
    for ep in episodes:
        n = ep.x.shape[1] // 5
        q = np.asarray(ep.x[:, :n], dtype=np.float64) + np.asarray(ep.x[:, 4 * n:], dtype=np.float64)
        s1 = q.sum(0) if s1 is None else s1 + q.sum(0)
        s2 = (q * q).sum(0) if s2 is None else s2 + (q * q).sum(0)
        total += q.shape[0]
    if not total:
        raise ValueError("absolute_position_stats: no samples")
    mean = s1 / total
    var = np.maximum(s2 - total * mean**2, 0.0) / max(total - 1, 1)
    return mean, np.maximum(np.sqrt(var), min_std)


class AbsoluteInputs(nn.Module):
    """(B, L, 5n) z-scored ``[dq, qdot, qddot, u, q0]`` -> (B, L, 4n) z-scored ``[q, qdot, qddot, u]``.

    ``q_z = dq_z a + q0_z b + c`` with ``a = s_dq / s_q``, ``b = s_q0 / s_q``, ``c = (m_dq + m_q0 - m_q) / s_q``
    (m, s: training means and stds). a, b, c are persistent buffers, so they live in the checkpoint's weights;
    set them with :meth:`set_stats` before training.
    """

    def __init__(self, n_joints: int):
        super().__init__()
        self.n = int(n_joints)
        self.register_buffer("scale_dq", torch.ones(self.n))
        self.register_buffer("scale_q0", torch.ones(self.n))
        self.register_buffer("shift", torch.zeros(self.n))

    @torch.no_grad()
    def set_stats(self, norm_stats, q_mean: np.ndarray, q_std: np.ndarray) -> None:
        """Fill the buffers from the pipeline's :class:`~estimator.data.NormStats` and the q statistics."""
        n = self.n
        m, s = np.asarray(norm_stats.mean_i, np.float64), np.asarray(norm_stats.std_i, np.float64)
        q_mean, q_std = np.asarray(q_mean, np.float64), np.asarray(q_std, np.float64)
        self.scale_dq.copy_(torch.as_tensor(s[:n] / q_std))
        self.scale_q0.copy_(torch.as_tensor(s[4 * n:] / q_std))
        self.shift.copy_(torch.as_tensor((m[:n] + m[4 * n:] - q_mean) / q_std))

    def forward(self, x: Tensor) -> Tensor:
        n = self.n
        q = x[..., :n] * self.scale_dq + x[..., 4 * n:] * self.scale_q0 + self.shift
        return torch.cat([q, x[..., n:4 * n]], dim=-1)


@torch.no_grad()
def authors_init(model: nn.Module, generator: torch.Generator | None = None) -> nn.Module:
    """The authors' ``initialize_params`` (digest §1.9), treating BatchNorm like the other norms (weight 1, bias 0)."""
    initialize_params(model, generator)
    for module in model.modules():
        if isinstance(module, nn.modules.batchnorm._BatchNorm) and module.affine:
            module.weight.fill_(1.0)
            module.bias.zero_()
    return model


class BaselineModel(nn.Module):
    """Base class: subclasses implement :meth:`predict` on x' and set ``output`` ('point', 'sequence', 'gaussian')."""

    #: 'point' -> predict returns (B, 6); 'sequence' -> (B, T, 6); 'gaussian' -> ((B, T, 6) mean, (B, T, 6) logvar)
    output: str = "sequence"

    def __init__(self, config: BaselineConfig):
        super().__init__()
        self.config = config
        self.inputs = AbsoluteInputs(config.n_joints)

    def finish_init(self, seed: int | None) -> None:
        """Apply the configured initialisation (seeded without touching the global RNG when ``seed`` is given)."""
        if self.config.init != "authors":
            return
        generator = None if seed is None else torch.Generator().manual_seed(int(seed))
        authors_init(self, generator)
        self.reset_special_parameters(generator)

    def reset_special_parameters(self, generator: torch.Generator | None) -> None:
        """Hook for parameters the generic initialisation does not cover (RBF centres, ...)."""

    def set_input_stats(self, norm_stats, q_mean: np.ndarray, q_std: np.ndarray) -> None:
        self.inputs.set_stats(norm_stats, q_mean, q_std)

    def _check_input(self, x: Tensor) -> None:
        cfg = self.config
        if x.ndim != 3 or x.shape[1:] != (cfg.seq_len, cfg.n_inputs):
            raise ValueError(f"{type(self).__name__}: expected x of shape (B, {cfg.seq_len}, {cfg.n_inputs}) = "
                             f"(B, L, 5n), got {tuple(x.shape)}")

    def predict(self, xp: Tensor):  # noqa: ANN201 - see ``output``
        """x' (B, L, 4n) -> prediction in normalised units (see :attr:`output`)."""
        raise NotImplementedError

    def forward(self, x: Tensor, channel_mask: Tensor | None = None, sample: bool | None = None,
                generator: torch.Generator | None = None) -> FDNOutput:
        """FDN-compatible forecast (B, T, 6) from the z-scored 5n input (``channel_mask`` must be None or all True;
        ``sample`` draws from Gaussian models)."""
        self._check_input(x)
        if channel_mask is not None and not bool(torch.as_tensor(channel_mask).all()):
            raise ValueError(f"{type(self).__name__}: channel masks are not supported by the baselines")
        pred = self.predict(self.inputs(x.float()))
        b, t = x.shape[0], self.config.pred_len
        if self.output == "gaussian":
            mu, logvar = pred
            zeros = torch.zeros_like(mu)
            draw = None
            if sample:
                eps = torch.randn(mu.shape, generator=generator, dtype=mu.dtype, device=mu.device)
                draw = mu + torch.exp(0.5 * logvar) * eps
            return FDNOutput(zeros, mu, logvar, draw)
        if self.output == "point":
            pred = pred[:, None, :].expand(b, t, pred.shape[-1])
        zeros = torch.zeros_like(pred)
        return FDNOutput(pred, zeros, zeros, zeros if sample else None)

    def training_loss(self, batch) -> tuple[Tensor, dict[str, float]]:  # noqa: ANN001 - WindowBatch
        """The family's objective on a :class:`~estimator.data.WindowBatch` -> (loss, {term: value})."""
        xp = self.inputs(batch.x.float())
        pred = self.predict(xp)
        if self.output == "point":
            loss = torch.mean((pred - batch.y_now).square())
            return loss, {"mse": float(loss.detach())}
        if self.output == "gaussian":
            from estimator.losses import gaussian_nll

            mu, logvar = pred
            loss = gaussian_nll(batch.y, mu, logvar)
            return loss, {"nll": float(loss.detach())}
        loss = torch.mean((pred - batch.y).square())
        return loss, {"mse": float(loss.detach())}

    def prepare_training(self, windows, seed: int) -> None:  # noqa: ANN001 - WindowDataset
        """Hook run once before training with the training windows (GPR: inducing points, data count)."""
