# stage=rft
name: rft
