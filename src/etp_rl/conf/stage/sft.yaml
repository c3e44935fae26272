# stage=sft
name: sft
