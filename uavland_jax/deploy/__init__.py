"""A trained controller out of JAX: the exported format and its NumPy reference
(numpy_controller.py, NumPy only), the JAX side of export and back (export.py), the C99 code
and its runtime (c_source.py), the actor as ONNX (onnx_actor.py). export.py at the repository's
top level is the command line."""
