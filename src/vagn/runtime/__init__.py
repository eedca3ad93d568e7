"""What runs on the robot: the model file, the preprocessing, the context policy, the bundle and
the ROS1 node.

Robots on ROS Noetic run Python 3.8 with an old torch, so this package keeps to Python 3.8
syntax and library calls (`make lint` checks it with vermin) and imports no training code:
numpy and cv2, onnxruntime (or torch for the TorchScript file when onnxruntime is absent), yaml.
"""
