# stage=eval
name: eval
