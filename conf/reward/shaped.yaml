# the released environments' shaped reward (ADROIT.md)
type: shaped
