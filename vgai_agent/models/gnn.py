"""Graph networks over one-exchange-per-step radios: DAGNN (eqs. 7-9) and GRNN (eqs. 10-12).

Every model is written as a *local step* an agent runs on its own row, plus the fold of what
its neighbours sent at t-1:

    received_i(t) = sum_{j in N_i(t)} s_ij(t) * sent_j(t-1)          (eq. 6, one radio exchange)
    u_i(t), sent_i(t), hidden_i(t) = local_step(x_i(t), received_i(t), hidden_i(t-1))

The batched form is the same step with ``received = S(t) @ sent(t-1)`` for the whole team, so
the per-agent (distributed) and batched (training) forms compute the same numbers. The shift
registers: tap k of a time-delayed filter of signal y is y_k(t) = S(t) y_{k-1}(t-1), y_0(t) =
y(t), so y_k(t) = S(t) S(t-1) ... S(t-k+1) y(t-k) as in eqs. (7) and (10); an agent sends its
taps 0..K-2 at t and receives its neighbours' as taps 1..K-1 at t+1.

- DAGNN: z^d_i(t) = [x_i(t), [S x(t-1)]_i, ..., [S..S x(t-K+1)]_i] -> per-agent MLP, eq. (9).
- GRNN: Z(t) = tanh(A(X; S) + B(Z(t-1); S)), U = C(Z; S) (sigma_o = identity, then an optional
  per-agent MLP), with K-tap time-delayed filters A, B and a ``c_taps``-tap filter C.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn


def mlp(d_in: int, widths: Sequence[int], d_out: int) -> nn.Sequential:
    """ReLU MLP ``d_in -> widths... -> d_out`` (linear output). The ReLUs work in place: the
    same numbers (and gradients: a Linear's backward needs its input, not its output) without
    a second (rows, width) array per layer, which at N = 10,000 rows of the shipped 4 x 1024
    DAGNN was ~10 % of its step (BENCHMARKS.md, "Large swarms")."""
    layers: list[nn.Module] = []
    d = d_in
    for w in widths:
        layers += [nn.Linear(d, int(w)), nn.ReLU(inplace=True)]
        d = int(w)
    layers.append(nn.Linear(d, d_out))
    return nn.Sequential(*layers)


def delayed_aggregation(x: torch.Tensor, s: torch.Tensor, k: int) -> torch.Tensor:
    """Eq. (7) for every step of a window at once.

    x: (B, T, N, F) signal, s: (B, T, N, N) GSOs. Returns (B, T, N, K, F) with tap k at t equal
    to S(t) ... S(t-k+1) x(t-k); registers are zero before the window's first step.
    """
    taps = [x]
    for _ in range(1, k):
        prev = taps[-1]
        nxt = torch.zeros_like(x)
        if x.shape[1] > 1:
            nxt[:, 1:] = s[:, 1:] @ prev[:, :-1]
        taps.append(nxt)
    return torch.stack(taps, dim=3)


class GraphPolicy(nn.Module):
    """Interface of the graph networks: sizes, local step and batched sequence form."""

    in_features: int
    msg_dim: int
    hidden_dim: int

    def initial_state(self, n: int, batch: tuple[int, ...] = ()) -> tuple[torch.Tensor,
                                                                           torch.Tensor]:
        """(sent (…, n, msg_dim), hidden (…, n, hidden_dim)) before step 0: all zero."""
        return (torch.zeros(*batch, n, self.msg_dim), torch.zeros(*batch, n, self.hidden_dim))

    def local_step(self, x: torch.Tensor, received: torch.Tensor, hidden: torch.Tensor
                   ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        raise NotImplementedError

    def forward_seq(self, x: torch.Tensor, s: torch.Tensor, tbptt: int | None = None
                    ) -> torch.Tensor:
        """Generic batched form: x (B, T, N, F), s (B, T, N, N) -> u (B, T, N, 2).

        Registers start at zero at the window's first step; ``tbptt`` detaches the recurrent
        state every that many steps (truncated BPTT)."""
        b, t_len, n, _ = x.shape
        sent, hidden = self.initial_state(n, (b,))
        out = []
        for t in range(t_len):
            if tbptt and t > 0 and t % tbptt == 0:
                sent, hidden = sent.detach(), hidden.detach()
            received = s[:, t] @ sent
            u, sent, hidden = self.local_step(x[:, t], received, hidden)
            out.append(u)
        return torch.stack(out, dim=1)


class DAGNN(GraphPolicy):
    """Delayed-aggregation GNN: K taps of x, then a shared per-agent MLP (eq. 9)."""

    def __init__(self, in_features: int, k: int = 4, widths: Sequence[int] = (1024,) * 4,
                 out_dim: int = 2) -> None:
        super().__init__()
        if k < 1:
            raise ValueError(f"DAGNN needs K >= 1 taps, got {k}")
        self.in_features, self.k = in_features, k
        self.msg_dim = (k - 1) * in_features
        self.hidden_dim = 0
        self.net = mlp(k * in_features, widths, out_dim)

    def local_step(self, x: torch.Tensor, received: torch.Tensor, hidden: torch.Tensor
                   ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """received = taps 1..K-1 (neighbours' taps 0..K-2 folded); sends taps 0..K-2."""
        taps = torch.cat([x, received], dim=-1)
        return self.net(taps), taps[..., : self.msg_dim], hidden

    def forward_seq(self, x: torch.Tensor, s: torch.Tensor, tbptt: int | None = None
                    ) -> torch.Tensor:
        """Vectorized over time (no recurrence in a DAGNN); equal to the step-by-step form."""
        z = delayed_aggregation(x, s, self.k)
        return self.net(z.flatten(-2))


class GRNN(GraphPolicy):
    """Graph recurrent NN, eqs. (10)-(12), with per-step shift registers for A, B and C."""

    def __init__(self, in_features: int, hidden: int = 64, k: int = 4, c_taps: int = 1,
                 readout: Sequence[int] = (), out_dim: int = 2) -> None:
        super().__init__()
        if k < 1 or c_taps < 1:
            raise ValueError(f"GRNN needs K >= 1 and c_taps >= 1, got K={k}, c_taps={c_taps}")
        self.in_features, self.k, self.c_taps, self.hidden_dim = in_features, k, c_taps, hidden
        self._ny, self._nw = (k - 1) * in_features, (k - 1) * hidden
        self._nc = (c_taps - 1) * hidden
        self.msg_dim = self._ny + self._nw + self._nc
        self.a = nn.Linear(k * in_features, hidden)  # A_0..A_{K-1} stacked, plus a bias
        self.b = nn.Linear(k * hidden, hidden, bias=False)  # B_0..B_{K-1}
        self.c = mlp(c_taps * hidden, readout, out_dim)  # C_0..C_{Kc-1} (+ optional MLP)

    def local_step(self, x: torch.Tensor, received: torch.Tensor, hidden: torch.Tensor
                   ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        ry = received[..., : self._ny]
        rw = received[..., self._ny: self._ny + self._nw]
        rc = received[..., self._ny + self._nw:]
        ytaps = torch.cat([x, ry], dim=-1)  # taps of X for filter A
        wtaps = torch.cat([hidden, rw], dim=-1)  # taps of Z(t-1) for filter B
        z = torch.tanh(self.a(ytaps) + self.b(wtaps))
        ctaps = torch.cat([z, rc], dim=-1)  # taps of Z(t) for filter C
        sent = torch.cat([ytaps[..., : self._ny], wtaps[..., : self._nw],
                          ctaps[..., : self._nc]], dim=-1)
        return self.c(ctaps), sent, z
