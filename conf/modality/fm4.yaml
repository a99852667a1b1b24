# FM4: velocity withheld, position only (the paper's code still passed velocity; this does not).
name: fm4
channels: [x]
