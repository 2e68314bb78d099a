"""The bimodal encoders (a CNN for frames, an RNN for text), the frozen-encoder observation
(guidance), and the image-text pair tables they are trained on."""
