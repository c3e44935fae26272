# Paper-size planner (docs/reference.md §5): 768-d, 12 text, 2 panorama, 4 DPFT layers, 12 heads (204.6M params
# without the MLM head, which navigation discards). Keys = PlannerConfig fields
# (etp_rl/models/config.py documents each); make_planner(cfg.model) builds it.
name: paper
hidden_size: 768         # reference
num_heads: 12            # reference
ffn_size: 3072           # reference
num_text_layers: 12      # reference
num_pano_layers: 2       # reference
num_dpft_layers: 4       # reference
text_hidden_size: null   # text encoder width; null = hidden_size (see tiny_minilm.yaml)
text_num_heads: null     # null = num_heads
text_ffn_size: null      # null = ffn_size
vocab_size: 30522        # bert-base-uncased ids (the contract's tokenizer)
max_position: 512
type_vocab_size: 2
num_task_embeddings: 4   # 0 none/pad, 1 R2R-style, 2 RxR-style, 3 augmented
max_step: 100            # step-embedding rows
rgb_dim: 512             # reference CLIP ViT-B/32 (set 1280 for the EfficientNet-Lite0 encoder)
depth_dim: 128           # reference ddppo ResNet-50 depth
angle_dim: 4
dropout: 0.1             # reference dropout_rate
attn_dropout: 0.1
task_drop_prob: 0.1      # whole-sample task-embedding drop in training (reference 0.1)
layer_norm_eps: 1.0e-12
pano_layer_norm_eps: 1.0e-12
pretrained_text: null    # no 768-d BERT ships offline; give a local HF folder (bert-base-uncased layout) to init
tokenizer: minilm        # bert-base-uncased vocab shipped with all-MiniLM-L6-v2
dropout_in_sampling: true  # reference: dropout on while sampling rollouts (docs/reference.md §8.1)
dropout_in_frozen: true    # reference: frozen parts' dropout follows train mode (docs/reference.md §8.3)
text_cache: true           # reuse text embeddings across an episode's steps when grad is off
pano_cache: true           # reuse panorama embeddings across a rollout's steps (encode each node once)
text_packing: true         # text layers compute on real tokens only (false: padded, as the reference)
autocast_bf16: false       # bfloat16 autocast for the forward (logits stay float32)
bf16_inference: false      # grad-free calls (rollouts, evaluation) on a cached bf16 weight copy
bf16_training: false       # calls with grad on a differentiable bf16 weight cast (fp32 master weights)
