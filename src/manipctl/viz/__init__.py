"""What a run looks like: its figures (:mod:`.plots`, cached by :mod:`.figcache`), its
animation (:mod:`.animate`) and its report (:mod:`.report`). Drawing takes arrays
and a robot, never a scenario."""
