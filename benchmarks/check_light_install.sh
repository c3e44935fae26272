#!/usr/bin/env bash
# The light distribution in a fresh virtualenv that holds only torch, torchrl and tensordict:
# build etp-rl-grpo from this checkout, install it, check what it pulled and run a GRPO step with it.
#   bash benchmarks/check_light_install.sh [VENV_DIR]      (default /tmp/etp-rl-grpo-venv; removed at the end)
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
VENV="${1:-/tmp/etp-rl-grpo-venv}"
rm -rf "$VENV"
python3 -m venv "$VENV"
trap 'rm -rf "$VENV"' EXIT
"$VENV/bin/pip" install -q --no-cache-dir torch==2.13.0 torchrl==0.15.0 tensordict==0.15.7
"$VENV/bin/pip" freeze | sort > "$VENV/before.txt"
"$VENV/bin/pip" install -q --no-cache-dir "$ROOT/packaging/etp-rl-grpo"
"$VENV/bin/pip" freeze | sort > "$VENV/after.txt"
echo "the venv before it: $(tr "\n" " " < "$VENV/before.txt")"
echo "packages the light install added:"
comm -13 "$VENV/before.txt" "$VENV/after.txt"
echo "installed files:"
"$VENV/bin/pip" show -f etp-rl-grpo | sed -n '/^Files:/,$p'
cd /tmp  # import the installed copy, not the checkout
OMP_NUM_THREADS=1 "$VENV/bin/python" - <<'PY'
import sys

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.modules import MaskedCategorical, ProbabilisticActor

import etp_rl
from etp_rl.collectors import GroupRollout, flatten_trajectories, group_rollout  # noqa: F401
from etp_rl.objectives import CISPOLoss, DAPOLoss, GroupAdvantage, GRPOLoss

assert "/tmp/" in etp_rl.__file__ and "site-packages" in etp_rl.__file__, etp_rl.__file__
heavy = [m for m in ("numba", "h5py", "transformers", "matplotlib", "hydra", "gymnasium", "scipy") if m in sys.modules]
assert not heavy, heavy
try:
    import etp_rl.nav  # noqa: F401
except ImportError:
    pass
else:
    raise AssertionError("the light install ships etp_rl.nav")
torch.manual_seed(0)
body = TensorDictModule(torch.nn.Linear(4, 3), in_keys=["obs"], out_keys=["logits"])
actor = ProbabilisticActor(body, in_keys={"logits": "logits", "mask": "action_mask"},
                           distribution_class=MaskedCategorical, return_log_prob=True)
td = TensorDict(obs=torch.randn(8, 5, 4), action_mask=torch.ones(8, 5, 3, dtype=torch.bool),
                group_id=torch.arange(8).div(4, rounding_mode="floor")[:, None].expand(8, 5),
                next=TensorDict(reward=torch.randn(8, 5, 1), batch_size=[8, 5]), batch_size=[8, 5])
with torch.no_grad():
    td = actor(td)
td = GroupAdvantage(group_size=4)(td)
for cls in (GRPOLoss, DAPOLoss, CISPOLoss):
    loss = cls(actor)
    if loss.kl_to_ref_coeff is not None:
        loss.compute_ref_log_prob(td)
    out = loss(td)
    sum(v for k, v in out.items() if k.startswith("loss_")).backward()
    print(cls.__name__, {k: round(float(v.detach()), 4) for k, v in out.items() if k.startswith("loss_")})
print("light install OK:", etp_rl.__file__)
PY
