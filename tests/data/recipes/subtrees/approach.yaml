# A sub-tree: its own params (defaults), overridden by the include's `with:`.
description: Approach a target twice, then close the gripper.
params:
  target: home
  width: 0.04
tree:
  sequence:
    children:
      - repeat:
          count: 2
          child:
            timeout: {seconds: 5, child: {skill: _test_move, with: {pose: $target}}}
      - skill: _test_grip
        with: {width: $width}
