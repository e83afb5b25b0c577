"""The application layer the add-on, the command line and the batch script share (no bpy here either).

What a blur request is and its cache key (`request`), the names of its results (`naming`), the
record a world keeps of its blur (`record`), a blur run in stages with progress and cancel (`job`)
or in a child process (`worker`), an animated lens baked per frame (`animation`), what stops a
blur before it starts (`setup`) and what it will cost (`estimate`). Built on the library
(`cubefilt_core` itself), never the other way round (tests/test_layers.py).
"""
