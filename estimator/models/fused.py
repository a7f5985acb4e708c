"""Fused FDN computation: the same function as the reference forward, with far fewer, larger ops.

* The G modality encoders (4, or 3 with ``mask_u``; 1 shared for w/o ModSpec) run as one batched call on weights
  stacked along a group axis (``bmm`` / ``baddbmm``, fused QKV; attention per sequence with
  ``scaled_dot_product_attention``, or in eval mode as dense block-diagonal attention over a sample's channels).
* Patching (last-step replication), the kernel-3 token conv across patches and the positional encoding are one
  linear map per channel (L -> N*D), built from the conv weight with a fixed 0/1 routing tensor.
* FEF uses the exact real DFT matrix for rFFT; its irFFT is folded into that embedding map (F2 -> N*D). FPF's fixed
  (T, T) filter matrices are folded into the trend / residual-mean head weights (``A (W z + b) = (A W) z + A b``).
* Dropout uses :func:`estimator.models.layers.dropout.fast_dropout` (same distribution, cheaper on CPU).
* RevIN de-normalisation and the q0 latent are folded into the channel mixer:
  ``sum_c M[o,c] (z_c s_c + m_c + [c < n] ic) = sum_c (M[o,c] s_c) z_c + M m + (sum_{c<n} M[o,c]) ic``.

Everything is differentiable: :func:`fused_weights` builds the stacked/folded weights from a model's parameters
on every call (training), and :class:`estimator.models.fast.FastFDN` caches them once (inference).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from estimator.models.fdn_config import FDNConfig
from estimator.models.layers.dropout import fast_dropout
from estimator.models.layers.revin import revin_normalize

__all__ = ["FusedWeights", "fused_weights", "fused_forward"]


@dataclass
class FusedWeights:
    """Stacked / folded FDN weights (G = encoded groups, D = d_model, T = pred_len, C4 = 4n, F2 = 2(L//2+1))."""

    fef_gain: Tensor | None  # gated: (M, F2*C4) softplus kernels, [Re; Im] rows duplicated; uniform: (1, F2, C4)
    fef_gate_w: Tensor | None  # (M, L*C4)
    fef_gate_b: Tensor | None  # (M,)
    dft: Tensor | None  # (F2, L) real rFFT matrix
    embed: Tensor  # (G, F2, N*D) with FEF (irFFT folded in), else (G, L, N*D): patching + token conv
    pos: Tensor  # (1, 1, N*D) positional encoding (bias of the embedding)
    layers: list[dict[str, Tensor]]  # per layer: wqkv (G,D,3D) bqkv (G,1,3D) wo bo g1 b1 w1 bf1 w2 bf2 g2 b2
    norm_g: Tensor  # (G, 1, D)
    norm_b: Tensor
    q0: dict[str, Tensor]  # fc_in_w, fc_in_b, norm_g, norm_b, fc_out_w, fc_out_b
    mixer_w: Tensor  # (6, C4)
    mixer_b: Tensor  # (6,)
    head_w: Tensor  # (k*T, N*D) with FPF folded in, heads in order of head_names
    head_b: Tensor  # (k*T,)
    head_names: tuple[str, ...]
    block_mask: Tensor  # (S*N, S*N) additive block-diagonal mask for the dense eval attention (S sequences/group)

    def detached(self) -> FusedWeights:
        """Copy with every tensor detached and contiguous (for caching in inference)."""
        out = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Tensor):
                value = value.detach().contiguous()
            elif isinstance(value, dict):
                value = {k: v.detach().contiguous() for k, v in value.items()}
            elif isinstance(value, list):
                value = [{k: v.detach().contiguous() for k, v in d.items()} for d in value]
            out[f.name] = value
        return FusedWeights(**out)


_ROUTING_CACHE: dict[tuple[int, int, bool], np.ndarray] = {}


def patch_routing(seq_len: int, patch_len: int, circular: bool) -> Tensor:
    """(N, 3, P, L) 0/1 tensor: R[n, k, j, t] = 1 when token n's conv tap k, patch offset j reads input step t.

    Encodes the last-step replication padding, non-overlapping patches (stride P) and the kernel-3 conv across
    patches with circular (or zero) padding, so ``tokens[n, d] = sum_{k,j,t} W[d, j, k] R[n, k, j, t] x[t]``.
    """
    key = (int(seq_len), int(patch_len), bool(circular))
    if key not in _ROUTING_CACHE:
        n_patches = (seq_len - patch_len) // patch_len + 2
        r = np.zeros((n_patches, 3, patch_len, seq_len), dtype=np.float32)
        for n in range(n_patches):
            for k in range(3):
                m = n + k - 1
                if not 0 <= m < n_patches:
                    if not circular:
                        continue
                    m %= n_patches
                for j in range(patch_len):
                    r[n, k, j, min(m * patch_len + j, seq_len - 1)] = 1.0
        r.setflags(write=False)
        _ROUTING_CACHE[key] = r
    return torch.tensor(_ROUTING_CACHE[key])


def embedding_matrix(conv_weight: Tensor, routing: Tensor) -> Tensor:
    """(L, N*D) linear map of one channel's series to its N tokens, from the token conv weight (D, P, 3)."""
    emb = torch.einsum("djk,nkjt->tnd", conv_weight, routing)
    return emb.reshape(routing.shape[-1], -1)


def _stack(tensors: list[Tensor], transpose: bool = False, row: bool = False) -> Tensor:
    """Stack along a new group axis; ``transpose`` for Linear weights (out,in)->(in,out); ``row`` -> (G,1,X)."""
    out = torch.stack([t.t() if transpose else t for t in tensors])
    return out[:, None, :] if row else out


def fused_weights(model) -> FusedWeights:  # noqa: ANN001 - FDN (circular import avoided)
    """Build :class:`FusedWeights` from an :class:`~estimator.models.fdn.FDN` (differentiable)."""
    cfg: FDNConfig = model.config
    fef = model.fef
    names = model.encoded_modalities if cfg.modality_specific else ("shared",)
    encoders = [model.encoders[name] for name in names]
    routing = patch_routing(cfg.seq_len, cfg.patch_len, cfg.circular_patch_embedding)
    embed = _stack([embedding_matrix(e.token_embedding.conv.weight, routing) for e in encoders])  # (G, L, ND)
    fef_gain = dft = gate_w = gate_b = None
    if fef is not None:
        dft = fef.dft
        embed = torch.matmul(fef.idft.t(), embed)  # (G, F2, ND): irFFT folded into the embedding
        kernels = F.softplus(fef.kernel_weight)  # (F, C4, M)
        kernels = torch.cat([kernels, kernels], dim=0)  # (F2, C4, M)
        if fef.gate is not None:
            fef_gain = kernels.reshape(-1, cfg.n_filters).t()  # (M, F2*C4)
            gate_w, gate_b = fef.gate.weight, fef.gate.bias
        else:
            fef_gain = kernels.mean(dim=-1)[None]  # (1, F2, C4): uniform 1/M
    layers = []
    for i in range(cfg.e_layers):
        ls = [e.layers[i] for e in encoders]
        layers.append({
            "wqkv": _stack([torch.cat([layer.attention.q_proj.weight, layer.attention.k_proj.weight,
                                       layer.attention.v_proj.weight], dim=0) for layer in ls], transpose=True),
            "bqkv": _stack([torch.cat([layer.attention.q_proj.bias, layer.attention.k_proj.bias,
                                       layer.attention.v_proj.bias]) for layer in ls], row=True),
            "wo": _stack([layer.attention.out_proj.weight for layer in ls], transpose=True),
            "bo": _stack([layer.attention.out_proj.bias for layer in ls], row=True),
            "g1": _stack([layer.norm1.weight for layer in ls], row=True),
            "b1": _stack([layer.norm1.bias for layer in ls], row=True),
            "w1": _stack([layer.ffn_in.weight for layer in ls], transpose=True),
            "bf1": _stack([layer.ffn_in.bias for layer in ls], row=True),
            "w2": _stack([layer.ffn_out.weight for layer in ls], transpose=True),
            "bf2": _stack([layer.ffn_out.bias for layer in ls], row=True),
            "g2": _stack([layer.norm2.weight for layer in ls], row=True),
            "b2": _stack([layer.norm2.bias for layer in ls], row=True),
        })
    q0 = model.q0_encoder
    head_names = model.heads.names
    head_w, head_b = [], []
    for name in head_names:
        lin = model.heads.linears[name]
        filt = model.fpf_trend if name == "trend" else (model.fpf_residual if name == "mu" else None)
        if filt is None:
            head_w.append(lin.weight)
            head_b.append(lin.bias)
        else:
            head_w.append(filt.matrix @ lin.weight)
            head_b.append(filt.matrix @ lin.bias)
    return FusedWeights(
        fef_gain=fef_gain,
        fef_gate_w=gate_w,
        fef_gate_b=gate_b,
        dft=dft,
        embed=embed,
        pos=encoders[0].positional_encoding.reshape(1, 1, -1),
        layers=layers,
        norm_g=_stack([e.norm.weight for e in encoders], row=True),
        norm_b=_stack([e.norm.bias for e in encoders], row=True),
        q0={"fc_in_w": q0.fc_in.weight, "fc_in_b": q0.fc_in.bias, "norm_g": q0.norm.weight,
            "norm_b": q0.norm.bias, "fc_out_w": q0.fc_out.weight, "fc_out_b": q0.fc_out.bias},
        mixer_w=model.channel_mixer.weight,
        mixer_b=model.channel_mixer.bias,
        head_w=torch.cat(head_w, dim=0),
        head_b=torch.cat(head_b, dim=0),
        head_names=tuple(head_names),
        block_mask=block_diagonal_mask(_sequences_per_group(cfg), cfg.n_patches),
    )


def _sequences_per_group(cfg: FDNConfig) -> int:
    """Channels per encoder group for one sample: n (modality-specific) or all encoded channels (shared)."""
    n_enc = cfg.n_time_varying - (cfg.n_joints if cfg.mask_u else 0)
    return cfg.n_joints if cfg.modality_specific else n_enc


def _act(cfg: FDNConfig, x: Tensor) -> Tensor:
    return F.gelu(x) if cfg.activation == "gelu" else F.relu(x)


def _group_norm(x: Tensor, g: Tensor, b: Tensor) -> Tensor:
    """LayerNorm over the last axis with per-group affine g, b (G, 1, D)."""
    return torch.addcmul(b, F.layer_norm(x, x.shape[-1:]), g)


#: Dense block-diagonal attention is used in eval mode while G*S*H*k*N^2 stays below this many elements.
DENSE_ATTENTION_MAX_ELEMENTS = 2_000_000


def block_diagonal_mask(n_seq: int, n_tok: int) -> Tensor:
    """(k*N, k*N) additive mask: 0 within each sequence's N tokens, -inf across sequences."""
    blk = torch.arange(n_seq * n_tok) // n_tok
    return torch.where(blk[:, None] == blk[None, :], 0.0, float("-inf"))


def _attention(qkv: Tensor, g: int, s: int, n_tok: int, h: int, block_mask: Tensor, p_drop: float,
               training: bool, mode: str = "auto") -> Tensor:
    """Self-attention within each of the S sequences (N tokens) of every group: qkv (G, S*N, 3D) -> (G, S*N, D).

    In eval mode, ``k_block`` sequences at a time are attended as one dense (k N x k N) problem with a
    block-diagonal -inf mask (exactly zero weight across sequences): far fewer, larger matmuls. ``mode``:
    'auto' (dense for small eval batches), 'dense' (eval only) or 'sdpa' (per-sequence attention).
    """
    d = qkv.shape[-1] // 3
    e = d // h
    k_block = block_mask.shape[0] // n_tok
    dense = not training and s % k_block == 0 and k_block > 1 and (
        mode == "dense" or (mode == "auto" and g * s * h * k_block * n_tok * n_tok <= DENSE_ATTENTION_MAX_ELEMENTS))
    if dense:
        blocks = s // k_block
        t = k_block * n_tok
        parts = qkv.view(g * blocks, t, 3, h, e).permute(2, 0, 3, 1, 4).reshape(3, g * blocks * h, t, e)
        scores = torch.baddbmm(block_mask, parts[0], parts[1].transpose(1, 2), alpha=e**-0.5)
        out = torch.bmm(torch.softmax(scores, dim=-1), parts[2])  # (G*blocks*H, t, E)
        return out.view(g * blocks, h, t, e).transpose(1, 2).reshape(g, s * n_tok, d)
    parts = qkv.view(g * s, n_tok, 3, h, e).permute(2, 0, 3, 1, 4)
    if training and p_drop > 0.0:  # explicit softmax so the attention dropout uses the fast exact mask
        weights = torch.softmax(torch.matmul(parts[0], parts[1].transpose(-1, -2)) * e**-0.5, dim=-1)
        out = torch.matmul(fast_dropout(weights, p_drop, True), parts[2])
    else:
        out = F.scaled_dot_product_attention(parts[0], parts[1], parts[2])
    return out.transpose(1, 2).reshape(g, s * n_tok, d)


def _encoders(cfg: FDNConfig, w: FusedWeights, inputs: Tensor, training: bool, attention: str = "auto") -> Tensor:
    """(G, S, F2 or L) per-channel spectra (or series) -> (G, S*N, D) tokens through the stacked encoders."""
    g, s, _ = inputs.shape
    d, h, n_tok = cfg.d_model, cfg.n_heads, cfg.n_patches
    p_drop = cfg.dropout if training else 0.0
    tokens = torch.baddbmm(w.pos, inputs, w.embed)  # (G, S, N*D): patching, embedding and PE in one product
    x = fast_dropout(tokens, p_drop, training).view(g, s * n_tok, d)
    for lw in w.layers:
        qkv = torch.baddbmm(lw["bqkv"], x, lw["wqkv"])
        att = _attention(qkv, g, s, n_tok, h, w.block_mask, p_drop, training, attention)
        att = torch.baddbmm(lw["bo"], att, lw["wo"])
        x = _group_norm(x + fast_dropout(att, p_drop, training), lw["g1"], lw["b1"])
        y = fast_dropout(_act(cfg, torch.baddbmm(lw["bf1"], x, lw["w1"])), p_drop, training)
        y = fast_dropout(torch.baddbmm(lw["bf2"], y, lw["w2"]), p_drop, training)
        x = _group_norm(x + y, lw["g2"], lw["b2"])
    return _group_norm(x, w.norm_g, w.norm_b)


def fused_forward(cfg: FDNConfig, w: FusedWeights, x: Tensor, mask: Tensor | None,
                  training: bool = False, attention: str = "auto") -> tuple[Tensor, Tensor, Tensor]:
    """FDN forward on (B, L, 5n) with an effective (B, 5n) mask or None -> (trend, mu, raw clamped logvar).

    ``attention``: 'auto', 'dense' or 'sdpa' (see :func:`_attention`; export uses a fixed choice).
    """
    b = x.shape[0]
    n, c4, d, t = cfg.n_joints, cfg.n_time_varying, cfg.d_model, cfg.pred_len
    p_drop = cfg.dropout if training else 0.0
    if mask is not None:
        x = x.masked_fill(~mask[:, None, :], 0.0)
    x_delta, q0 = x[..., :c4], x[:, 0, c4:]
    mask_delta = None if mask is None else mask[:, :c4]
    mean = std = None
    if cfg.use_revin:
        x_delta, mean, std = revin_normalize(x_delta, mask_delta)
    n_enc = c4 - n if cfg.mask_u else c4  # u channels are last among the time-varying ones
    groups = n_enc // n if cfg.modality_specific else 1
    s_per = n_enc // groups
    if w.dft is not None:
        # FEF: per-sample gain on the [Re; Im] spectrum; its irFFT is folded into the embedding. Masked channels
        # are zero here and stay zero (the filter acts per channel), so no re-masking is needed.
        spec = torch.matmul(w.dft, x_delta[..., :n_enc])  # (B, F2, n_enc)
        if w.fef_gate_w is not None:
            alpha = torch.softmax(F.linear(x_delta.flatten(1), w.fef_gate_w, w.fef_gate_b), dim=-1)  # (B, M)
            gain = torch.matmul(alpha, w.fef_gain).view(b, -1, c4)[..., :n_enc]  # (B, F2, n_enc)
        else:
            gain = w.fef_gain[..., :n_enc]
        inputs = (spec * gain).view(b, -1, groups, s_per).permute(2, 0, 3, 1)  # (G, B, S, F2)
    else:
        inputs = x_delta[..., :n_enc].view(b, -1, groups, s_per).permute(2, 0, 3, 1)  # (G, B, S, L)
    inputs = inputs.reshape(groups, b * s_per, -1)
    tokens = _encoders(cfg, w, inputs, training, attention=attention)  # (G, B*S*N, D)
    n_tok = cfg.n_patches
    z = tokens.view(groups, b, s_per, n_tok * d).transpose(0, 1).reshape(b, n_enc, n_tok * d)
    # channel mixer with RevIN de-normalisation and the q0 latent folded in
    mix = w.mixer_w  # (6, C4)
    if cfg.use_revin:
        mix_eff = mix[None, :, :n_enc] * std[:, :, :n_enc]  # (B, 6, n_enc)
        shift = torch.matmul(mean[:, 0, :], mix.t()) + w.mixer_b  # (B, 6)
    else:
        mix_eff = mix[None, :, :n_enc].expand(b, -1, -1)
        shift = w.mixer_b.expand(b, -1)
    q = w.q0
    ic = F.layer_norm(F.linear(q0, q["fc_in_w"], q["fc_in_b"]), (q["fc_in_w"].shape[0],), q["norm_g"], q["norm_b"])
    ic = F.linear(fast_dropout(_act(cfg, ic), p_drop, training), q["fc_out_w"], q["fc_out_b"])  # (B, D)
    offset = shift[:, :, None] + mix[:, :n].sum(dim=1)[None, :, None] * ic[:, None, :]  # (B, 6, D)
    zm = torch.bmm(mix_eff, z).view(b, cfg.n_outputs, n_tok, d) + offset[:, :, None, :]
    flat = fast_dropout(zm.reshape(b * cfg.n_outputs, n_tok * d), p_drop, training)
    out = F.linear(flat, w.head_w, w.head_b).view(b, cfg.n_outputs, len(w.head_names), t).permute(2, 0, 3, 1)
    heads = dict(zip(w.head_names, out.unbind(0), strict=True))
    zeros = x.new_zeros(b, t, cfg.n_outputs)
    trend = heads.get("trend", zeros)
    mu = heads.get("mu", zeros)
    logvar = heads["logvar"].clamp(cfg.logvar_min, cfg.logvar_max) if "logvar" in heads else zeros
    return trend, mu, logvar
