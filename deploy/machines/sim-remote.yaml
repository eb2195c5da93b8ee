# The firmware against a plant in another process or on another host (`felfw sim --lockstep` or
# `--realtime`, listening on tcp/127.0.0.1:7450 by default). In lockstep `felfw run` steps its
# clock with the plant's tick messages, so the run reproduces the in-process floats exactly.
extends: [firmware]
bus:
  connect: ["tcp/127.0.0.1:7450"]
plugins:
  plant_in:
    type: sim.remote
    params: {mode: lockstep}
  plant_out:
    type: sim.remote_cmd
    params: {mode: lockstep}
