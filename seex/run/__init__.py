"""Running seex: the one training loop, pre-training / fine-tuning / evaluation, checkpoints."""
