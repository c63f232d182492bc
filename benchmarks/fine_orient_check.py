"""Does L_orient alone align decoded strands with a constant field? 200 roots on the template head, per-strand
codes optimised directly (Adam) against 1 - |b . beta| for two constant beta fields. Usage:
    .venv/bin/python benchmarks/fine_orient_check.py results/prior/strand_vae.pt [lr] > benchmarks/reports/.../fine_orient_check.txt
"""
import sys, torch, numpy as np
sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1] / "tests"))
from test_fine import _sphere_grid
from hairlib.head.template import template_head
from hairlib.prior.vae import load_strand_vae
from hairlib.fine.decode import StrandDecoder, sample_scalp_roots
from hairlib.fine.losses import loss_orient, SurfaceIndex
torch.set_num_threads(1)
vae = load_strand_vae(sys.argv[1], "cpu")
head = template_head()
roots = sample_scalp_roots(head, head.v_template, 200, seed=0)
dec = StrandDecoder(vae, roots)
for beta in [(0.0, -1.0, 0.0), (0.0, 0.0, 1.0)]:
    g = _sphere_grid(0.5, n=17, half=0.6, beta=beta)
    z = torch.zeros(200, vae.latent_dim, requires_grad=True)
    opt = torch.optim.Adam([z], lr=float(sys.argv[2]) if len(sys.argv) > 2 else 1e-2)
    surf = SurfaceIndex(np.zeros((1, 3)))
    for it in range(201):
        s = dec.decode_codes(z, roots)
        l, m = loss_orient(s, g, surf, 1.0, 1e9)
        if it % 50 == 0:
            L = (s[:, 1:] - s[:, :-1]).norm(dim=-1).sum(1).mean()
            print("beta", beta, "it", it, "L_orient %.3f" % float(l.detach()), "points", m, "mean length %.3f m" % float(L.detach()), flush=True)
        opt.zero_grad(); l.backward(); opt.step()
