"""The weight policies: the kinds registered once (:mod:`.kinds`), the value a run names
one by (:mod:`.policy_spec`) and the policies that solve the sampling instant themselves
(:mod:`.solving`)."""
