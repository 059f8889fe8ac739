#!/usr/bin/env python3
"""PyTorch CPU reference for `cargo xtask bench-model`.

The same network as forefly-model's `ForeFly` forward (module by module, same
widths, same token counts): trajectory encoder, foresight query priming
(cross-attention to the recent and route memories), the Llama decoder (RMSNorm,
rotate-half RoPE, grouped-query attention, SwiGLU) over
[instruction; trajectory; 5 x 17 view tokens; Q^p; Q^c; Q^a], the shared
projection g and the FGAR head. The visual encoder is frozen and its features
are inputs, as in the Rust benchmark. A train step is forward + L_W + L_A +
backward + AdamW, like the Rust one.

Prints one JSON object: {"preset", "batch", "threads", "forward_per_s",
"forward_cores", "train_cores" (CPU time over wall time),
"train_steps_per_s", "torch"}.
"""

import argparse
import json
import math
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

PRESETS = {
    # vocab, d, layers, heads, kv heads, d_ff, head_dim  (forefly-model's presets)
    "tiny": dict(vocab=512, d=32, layers=2, heads=4, kv=2, ff=64, hd=8),
    "small": dict(vocab=2048, d=128, layers=4, heads=4, kv=2, ff=352, hd=32),
}


class RMSNorm(nn.Module):
    def __init__(self, d, eps=1e-5):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(d))
        self.eps = eps

    def forward(self, x):
        return x * torch.rsqrt(x.pow(2).mean(-1, keepdim=True) + self.eps) * self.weight


def rope(x, cos, sin):
    h = x.shape[-1] // 2
    rot = torch.cat([-x[..., h:], x[..., :h]], dim=-1)
    return x * cos + rot * sin


class Layer(nn.Module):
    def __init__(self, c):
        super().__init__()
        d, hd = c["d"], c["hd"]
        self.h, self.kv, self.hd = c["heads"], c["kv"], hd
        self.q = nn.Linear(d, c["heads"] * hd, bias=False)
        self.k = nn.Linear(d, c["kv"] * hd, bias=False)
        self.v = nn.Linear(d, c["kv"] * hd, bias=False)
        self.o = nn.Linear(c["heads"] * hd, d, bias=False)
        self.gate = nn.Linear(d, c["ff"], bias=False)
        self.up = nn.Linear(d, c["ff"], bias=False)
        self.down = nn.Linear(c["ff"], d, bias=False)
        self.n1, self.n2 = RMSNorm(d), RMSNorm(d)

    def forward(self, x, cos, sin, mask):
        b, l, _ = x.shape
        y = self.n1(x)
        q = self.q(y).view(b, l, self.h, self.hd).transpose(1, 2)
        k = self.k(y).view(b, l, self.kv, self.hd).transpose(1, 2)
        v = self.v(y).view(b, l, self.kv, self.hd).transpose(1, 2)
        q, k = rope(q, cos, sin), rope(k, cos, sin)
        rep = self.h // self.kv
        k, v = k.repeat_interleave(rep, 1), v.repeat_interleave(rep, 1)
        a = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        x = x + self.o(a.transpose(1, 2).reshape(b, l, -1))
        y = self.n2(x)
        return x + self.down(F.silu(self.gate(y)) * self.up(y))


class ForeFly(nn.Module):
    def __init__(self, c, k_traj=16, n_q=17, n_a=4, mha_heads=4):
        super().__init__()
        d = c["d"]
        self.c = c
        self.embed = nn.Embedding(c["vocab"], d)
        self.layers = nn.ModuleList([Layer(c) for _ in range(c["layers"])])
        self.norm = RMSNorm(d)
        self.traj = nn.Linear(3, d)
        self.slots = nn.Parameter(torch.randn(k_traj, d) * 0.02)
        self.qp = nn.Parameter(torch.randn(n_q, d) * 0.02)
        self.qc = nn.Parameter(torch.randn(n_q, d) * 0.02)
        self.qa = nn.Parameter(torch.randn(n_a, d) * 0.02)
        mha = lambda: nn.MultiheadAttention(d, mha_heads, batch_first=True)
        self.prime_p, self.prime_c = mha(), mha()
        self.g = nn.Linear(d, d)
        self.attn_p, self.attn_c, self.attn_b = mha(), mha(), mha()
        self.film = nn.Linear(d, 2 * d)
        self.bias = nn.Linear(d, d)
        self.ln = nn.LayerNorm(d)
        self.hidden = nn.Linear(d, d)
        self.out = nn.Linear(d, 4)

    def forward(self, x):
        b = x["views"].shape[0]
        d = self.c["d"]
        qp = self.qp.expand(b, -1, -1)
        qc = self.qc.expand(b, -1, -1)
        qp = qp + self.prime_p(qp, x["recent"], x["recent"], key_padding_mask=x["recent_pad"])[0]
        qc = qc + self.prime_c(qc, x["route"], x["route"], key_padding_mask=x["route_pad"])[0]
        traj = (self.traj(x["traj"]) + self.slots) * (~x["traj_pad"]).unsqueeze(-1)
        qa = self.qa.expand(b, -1, -1)
        seq = torch.cat([self.embed(x["instr"]), traj, x["views"], qp, qc, qa], 1)
        pad = torch.cat(
            [x["instr_pad"], x["traj_pad"], torch.zeros(b, seq.shape[1] - x["instr_pad"].shape[1] - x["traj_pad"].shape[1], dtype=torch.bool)],
            1,
        )
        l = seq.shape[1]
        # Positions skip padding, as in forefly-model's Llama.
        pos = (~pad).long().cumsum(1) - 1
        pos = pos.clamp_min(0).float()
        hd = self.c["hd"]
        inv = 1.0 / (10000.0 ** (torch.arange(0, hd, 2).float() / hd))
        ang = pos.unsqueeze(-1) * inv
        ang = torch.cat([ang, ang], -1).unsqueeze(1)
        cos, sin = ang.cos(), ang.sin()
        causal = torch.ones(l, l, dtype=torch.bool).tril()
        mask = causal.unsqueeze(0) & ~pad.unsqueeze(1)
        eye = torch.eye(l, dtype=torch.bool).unsqueeze(0)
        mask = (mask | eye).unsqueeze(1)
        h = seq
        for layer in self.layers:
            h = layer(h, cos, sin, mask)
        h = self.norm(h)
        n = self.qp.shape[0]
        h_a = h[:, l - 4 :]
        z_c = self.g(h[:, l - 4 - n : l - 4])
        z_p = self.g(h[:, l - 4 - 2 * n : l - 4 - n])
        c_p = self.attn_p(h_a, z_p, z_p)[0]
        r_c = self.attn_c(c_p, z_c, z_c)[0]
        gamma, beta = self.film(r_c).split(d, -1)
        t_p = (1 + gamma) * c_p + beta
        b_c = self.bias(self.attn_b(h_a.detach(), z_c.detach(), z_c.detach())[0])
        y = self.ln(h_a + t_p + b_c).mean(1)
        a = self.out(F.gelu(self.hidden(y)))
        direction = F.normalize(a[:, :3], dim=-1, eps=1e-6)
        magnitude = F.softplus(a[:, 3])
        return z_p, z_c, direction, magnitude


def batch(c, b, instr=24, k=16, recent=4 * 17, route=6):
    d = c["d"]
    ids = torch.randint(1, c["vocab"], (b, instr))
    instr_pad = torch.zeros(b, instr, dtype=torch.bool)
    instr_pad[:, instr - 4 :] = True
    traj_pad = torch.zeros(b, k, dtype=torch.bool)
    traj_pad[:, : k // 2] = True
    return dict(
        instr=ids,
        instr_pad=instr_pad,
        traj=torch.randn(b, k, 3),
        traj_pad=traj_pad,
        views=torch.randn(b, 85, d),
        recent=torch.randn(b, recent, d),
        recent_pad=torch.zeros(b, recent, dtype=torch.bool),
        route=torch.randn(b, route, d),
        route_pad=torch.zeros(b, route, dtype=torch.bool),
    )


def rate(fn, seconds):
    """Calls per second, and the process's CPU time over wall time."""
    fn()  # warm-up
    n, start, cpu = 0, time.perf_counter(), time.process_time()
    while True:
        fn()
        n += 1
        el = time.perf_counter() - start
        if el >= seconds and n >= 3:
            return n / el, (time.process_time() - cpu) / el


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", choices=sorted(PRESETS), default="small")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=3.0)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    c = PRESETS[a.preset]
    model = ForeFly(c)
    x = batch(c, a.batch)
    tz_p = torch.randn(a.batch, 17, c["d"])
    tz_c = torch.randn(a.batch, 17, c["d"])
    td = F.normalize(torch.randn(a.batch, 3), dim=-1)
    tm = torch.rand(a.batch)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4, weight_decay=0.01)

    def forward():
        with torch.no_grad():
            model(x)

    def step():
        z_p, z_c, d, m = model(x)
        l_w = (z_p - tz_p).pow(2).mean() + (z_c - tz_c).pow(2).mean()
        l_a = (1 - (d * td).sum(-1)).mean() + (m - tm).abs().mean()
        loss = l_w + l_a
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()

    fwd, fwd_cores = rate(forward, a.seconds)
    train, train_cores = rate(step, a.seconds)
    print(
        json.dumps(
            dict(
                preset=a.preset,
                batch=a.batch,
                threads=a.threads,
                forward_per_s=fwd,
                train_steps_per_s=train,
                forward_cores=fwd_cores,
                train_cores=train_cores,
                torch=torch.__version__,
                cpu_capability=torch.backends.cpu.get_cpu_capability(),
            )
        )
    )


if __name__ == "__main__":
    main()
