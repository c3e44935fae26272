"""The Hydra configs (``pkg://etp_rl.conf``).

``hydra/launcher/{joblib,submitit_slurm,submitit_local}.yaml`` carry this project's values for the launcher
plugins of the same names and are validated against the plugins' schemas; Hydra warns about such same-name
matching, which is intended here, so that one warning is silenced.
"""

import warnings

warnings.filterwarnings("ignore", message=r"(?s).*'hydra/launcher/(joblib|submitit_slurm|submitit_local)' is "
                        r"validated against ConfigStore schema with the same name")
