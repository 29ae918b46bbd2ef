"""Print the closed-loop figures of docs/control.md ("Closed-loop tests"): same runs as tests/test_closed_loop.py."""
import math, numpy as np
from hybridauv.control.laws import load_controller
from hybridauv.vehicle.forms import load_vehicle
from hybridauv.simulation.closed_loop import run_closed_loop
v=load_vehicle('oid1')
def enter(t, err, band):
    bad=np.nonzero(err>band)[0]
    return t[bad[-1]+1] if bad.size else 0.0
for name in ['msc_oid1','splane_oid1','pid_oid1']:
    c=load_controller(name)
    L=run_closed_loop(v,c,(2.0,0,5.0),400,nu0=[2,0,0,0,0,0]); 
    a=f"depth: {enter(L.t,abs(L['z']-5),0.25):.1f} s, max {L['z'].max():.3f} m"
    L=run_closed_loop(v,c,(2.0,math.radians(45),5.0),400,eta0=[0,0,5,0,0,0],nu0=[2,0,0,0,0,0])
    b=f"heading: {enter(L.t,abs(L['psi']-math.radians(45)),math.radians(2.25)):.1f} s, max {math.degrees(L['psi'].max()):.1f} deg"
    L=run_closed_loop(v,c,(2.0,0,5.0),400,eta0=[0,0,5,0,0,0],nu0=[1,0,0,0,0,0])
    d=f"speed: {enter(L.t,abs(L['u']-2),0.05):.1f} s, max {L['u'].max():.3f}"
    L=run_closed_loop(v,c,(0.3,0,5.0),400,eta0=[0,0,5,0,0,0],nu0=[0.3,0,0,0,0,0])
    e=f"hold: max {abs(L['z']-5).max():.3f} m, within 0.1 m from {enter(L.t,abs(L['z']-5),0.1):.1f} s"
    print(name, '|', a, '|', b, '|', d, '|', e)
