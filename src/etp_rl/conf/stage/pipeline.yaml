# stage=pipeline: pretrain -> sft -> rft, then each stage's best checkpoint evaluated (the default job)
name: pipeline
