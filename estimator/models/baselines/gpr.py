"""Sparse variational Gaussian process regression x'_t -> N(W_t, var) with gpytorch (digest §2.3).

Six independent GPs (one per wrench channel, ``IndependentMultitaskVariationalStrategy``), each with M learned
inducing points (initialised from the first M shuffled training samples), a constant mean and a scaled ARD-RBF
kernel over the 4n inputs; a multitask Gaussian likelihood. Trained on the negative variational ELBO with
``num_data`` = the **true number of training samples** (the authors passed the 1,024 initialisation samples,
over-weighting the KL term ~240x; digest §7 item 1). The forecast holds the predictive mean and variance of
``y`` (latent variance + noise) over the horizon; ``GPRConfig.score_probabilistic`` selects whether the std is
used when scoring (True) or only the mean, as the authors did (False).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from estimator.models.baselines.base import BaselineModel
from estimator.models.baselines.config import GPRConfig

__all__ = ["SparseGPR"]


def _svgp(num_tasks: int, inducing: Tensor):  # noqa: ANN202 - gpytorch ApproximateGP
    import gpytorch

    class _SVGP(gpytorch.models.ApproximateGP):
        def __init__(self) -> None:
            batch = torch.Size([num_tasks])
            dist = gpytorch.variational.CholeskyVariationalDistribution(inducing.shape[-2], batch_shape=batch)
            strategy = gpytorch.variational.IndependentMultitaskVariationalStrategy(
                gpytorch.variational.VariationalStrategy(self, inducing, dist, learn_inducing_locations=True),
                num_tasks=num_tasks,
            )
            super().__init__(strategy)
            self.mean_module = gpytorch.means.ConstantMean(batch_shape=batch)
            self.covar_module = gpytorch.kernels.ScaleKernel(
                gpytorch.kernels.RBFKernel(ard_num_dims=inducing.shape[-1], batch_shape=batch), batch_shape=batch)

        def forward(self, x: Tensor):  # noqa: ANN202
            return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))

    return _SVGP()


class SparseGPR(BaselineModel):
    """SVGP baseline; ``predict`` returns (mean (B, 6), log-variance (B, 6)) of the predictive distribution of y."""

    output = "gaussian_point"

    def __init__(self, config: GPRConfig | None = None, seed: int | None = None):
        import gpytorch

        config = config if config is not None else GPRConfig()
        super().__init__(config)
        generator = torch.Generator().manual_seed(0 if seed is None else int(seed))
        init = torch.randn(config.n_outputs, config.num_inducing, config.n_features, generator=generator)
        self.gp = _svgp(config.n_outputs, init)
        self.likelihood = gpytorch.likelihoods.MultitaskGaussianLikelihood(num_tasks=config.n_outputs)
        if config.lengthscale_init > 0:
            self.gp.covar_module.base_kernel.lengthscale = torch.full_like(
                self.gp.covar_module.base_kernel.lengthscale, config.lengthscale_init)
        self.num_data = 0
        """training samples the ELBO is weighted by (set by :meth:`prepare_training`)."""
        self.finish_init(seed)

    @torch.no_grad()
    def prepare_training(self, windows, seed: int) -> None:  # noqa: ANN001 - WindowDataset
        """Inducing points <- x' of the first M shuffled training windows' last rows; ``num_data`` <- all windows."""
        n = len(windows)
        order = np.random.default_rng(seed).permutation(n)[: self.config.num_inducing]
        batch = windows.batch(order, decompose=False)
        xp = self.inputs(batch.x.float())[:, -1]  # (m, 4n)
        if xp.shape[0] < self.config.num_inducing:  # tiny datasets: repeat with jitter
            reps = -(-self.config.num_inducing // xp.shape[0])
            g = torch.Generator().manual_seed(int(seed))
            xp = xp.repeat(reps, 1)[: self.config.num_inducing]
            xp = xp + 0.01 * torch.randn(xp.shape, generator=g)
        strategy = self.gp.variational_strategy.base_variational_strategy
        strategy.inducing_points.copy_(xp[None].expand_as(strategy.inducing_points))
        self.num_data = int(n)

    def predict(self, xp: Tensor) -> tuple[Tensor, Tensor]:
        dist = self.likelihood(self.gp(xp[:, -1]))
        var = dist.variance.clamp_min(1e-10)
        return dist.mean, var.log()

    def forward(self, x, channel_mask=None, sample=None, generator=None):  # noqa: ANN001, ANN201
        """Predictive mean in ``trend`` (so the mean-only scoring matches a deterministic model), log-variance in
        ``logvar``, both held over the horizon."""
        from estimator.models.fdn import FDNOutput

        self._check_input(x)
        import gpytorch

        with gpytorch.settings.fast_pred_var(), gpytorch.settings.skip_posterior_variances(False):
            mean, logvar = self.predict(self.inputs(x.float()))
        t = self.config.pred_len
        mean = mean[:, None].expand(-1, t, -1)
        logvar = logvar[:, None].expand(-1, t, -1)
        return FDNOutput(mean, torch.zeros_like(mean), logvar, None)

    def training_loss(self, batch) -> tuple[Tensor, dict[str, float]]:  # noqa: ANN001
        import gpytorch

        if self.num_data < 1:
            raise RuntimeError("SparseGPR.training_loss: call prepare_training(windows, seed) first (num_data unset)")
        mll = gpytorch.mlls.VariationalELBO(self.likelihood, self.gp, num_data=self.num_data)
        xp = self.inputs(batch.x.float())[:, -1]
        loss = -mll(self.gp(xp), batch.y_now)
        return loss, {"neg_elbo": float(loss.detach())}

    def parameter_count(self) -> int:
        """Parameters as the authors count them: only the lower triangle of the Cholesky variational covariance."""
        total = 0
        for name, p in self.named_parameters():
            if name.endswith("chol_variational_covar"):
                m = p.shape[-1]
                total += p.numel() // (m * m) * (m * (m + 1) // 2)
            else:
                total += p.numel()
        return total
