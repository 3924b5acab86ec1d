"""Small torch building blocks shared by the appearance embedder and the VP regressor (no torchvision)."""
