"""A recorder standing in for Maya in tests: `tests/maya_fake` on sys.path makes `import maya.cmds`,
`maya.api.OpenMaya` and `maya.api.OpenMayaAnim` resolve to a tiny scene graph (`maya_fake.scene`)
that implements only the calls the PFNN Maya client makes, and records every one of them."""
