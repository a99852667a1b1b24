# The paper code's FM4, defect included: it passed (x, v) and broadcast x's bounds over both,
# so velocity was still seen, squeezed into a few of x's bins. Set beside fm4 (x only).
name: fm4_paper
channels: [x, v]
bounds:
  v: [-1.2, 0.6]
