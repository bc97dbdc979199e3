"""pfnn-locomotion: path-following locomotion from the Phase-Functioned Neural Network.

Light on import: the DCC clients vendor `pfnn_locomotion.proto` and `pfnn_locomotion.client`, which must
not pull in numpy or onnxruntime. The engine lives in `pfnn_locomotion.engine.engine`.
"""

__version__ = "0.1.0"
