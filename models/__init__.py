"""Models: torch modules, procedural training data, training loops and weights I/O (no import of cell or skills).

unet.py (CableUNet, the cable segmenter), synth.py (procedural cable scenes with exact masks), train.py
(training loop with validation IoU per epoch), weights.py (save/load; shipped weights in models/weights/).
"""
