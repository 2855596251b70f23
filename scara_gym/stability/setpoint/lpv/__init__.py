"""The LPV set-point method's pieces: the inertia box with the exact ZOH at its corners (:mod:`.plant`), the loop
over it with its norm-bounded uncertainty (:mod:`.loop`), the SDP (:mod:`.sdp`) and its numpy proof
(:mod:`.proof`)."""
