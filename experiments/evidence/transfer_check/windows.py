#!/usr/bin/env python3
# Per 25k-step window of a metrics.csv: the low level's subgoal progress per 10 steps
# (initial − final distance to its subgoal, in f-units), |g|, Q, critic loss and the x,y distance
# at the end of training episodes.  Usage: windows.py RUN/metrics.csv ...
import csv,sys
for path in sys.argv[1:]:
    rows=list(csv.DictReader(open(path)))
    print(path.split('/')[-2])
    for lo in range(0,100000,25000):
        w=[r for r in rows if lo< int(r['step'])<=lo+25000 and r['low/subgoal_final_distance'] not in ('','NaN')]
        if not w: continue
        f=lambda k: sum(float(r[k]) for r in w if r[k] not in ('','NaN'))/max(1,sum(1 for r in w if r[k] not in ('','NaN')))
        print(f"  {lo//1000:>3}-{(lo+25000)//1000}k prog {f('low/subgoal_initial_distance')-f('low/subgoal_final_distance'):+.3f} |g| {f('low/subgoal_initial_distance'):.2f} lowQ {f('low/q'):.2f} critic {f('low/critic_loss'):.3f} train_final_dist {f('train/final_distance'):.2f}")
