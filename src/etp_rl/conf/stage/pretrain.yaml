# stage=pretrain
name: pretrain
