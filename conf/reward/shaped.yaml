# the released environments' shaped reward (mj_envs' hand tasks; the terms are in dexrl/envs/tasks/)
type: shaped
