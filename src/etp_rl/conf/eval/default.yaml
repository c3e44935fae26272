# Values come from the typed schema etp_rl.config (base_eval); override here or on the command line.
defaults:
  - base_eval
  - _self_
report: true            # write report.html into the run folder at the end (python -m etp_rl.report, docs/report.md)
trace: true             # trace.jsonl: per-step records the report draws (~6 KB per episode)
report_panoramas: 24    # episodes of the report with panorama strips (house world)
