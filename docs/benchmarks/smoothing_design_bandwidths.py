# One-off design study of the smoothed estimator (seeds 1000-1039; intervals there: Korn-Graubard with the n_eff cap).
# Output: docs/benchmarks/smoothing_design_bandwidths.txt. Not part of the package.
import sys, time, numpy as np
from scipy import stats
import envs
from scenario_risk.data import world
from scenario_risk.density.kde import kde_scales

scen, drv, n, m, ns = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
hs = np.array([0.05, 0.1, 0.15, 0.2, 0.3, 0.4])
w = world(scen); Pt = w.true_probability_of(drv)
def sim(X): return envs.rollout(X, controller=drv, scenario=scen)["collision"]
def cp_eff(est, se, n):
    # Korn-Graubard: CP with effective size
    if est <= 0: est_ = 0.0
    else: est_ = est
    neff = n if se <= 0 else min(n, max(1.0, est_*(1-est_)/se**2)) if est_>0 else n
    k = neff*est_
    lo = 0 if k<=0 else stats.beta.ppf(0.025, k, neff-k+1)
    hi = stats.beta.ppf(0.975, k+1, max(neff-k,1e-9))
    return lo, hi
out = {}
t0=time.time()
for s in range(1000, 1000+ns):
    rng = np.random.default_rng(s)
    X = w.sample(n, rng); U=np.log(X); sc=kde_scales(U)
    Z = rng.standard_normal((n, m, X.shape[1]))
    R = np.empty((n, len(hs)+1)); R[:,0]=sim(X)
    for l,h in enumerate(hs):
        R[:,l+1] = sim(np.exp(U[:,None,:]+h*sc*Z).reshape(-1,X.shape[1])).reshape(n,m).mean(1)
    H2 = np.concatenate([[0], hs**2])
    def add(name, c):
        e, se = c.mean(), c.std(ddof=1)/np.sqrt(n)
        out.setdefault(name, []).append((e, *cp_eff(e, se, n), se))
    add("empirical", R[:,0])
    for l,h in enumerate(hs): add(f"plain h={h}", R[:,l+1])
    for a,b in [(1,2),(2,4),(3,5),(4,6),(2,3),(3,4)]:
        h1,h2=hs[a-1],hs[b-1]
        c = (h2**2*R[:,a]-h1**2*R[:,b])/(h2**2-h1**2)
        add(f"lin {h1},{h2}", c)
    for top in (4,5,6):
        idx=list(range(0,top+1))
        A=np.vander(H2[idx],3,increasing=True); S=np.cov(R[:,idx].T)/n+1e-30*np.eye(len(idx))
        Wt=np.linalg.solve(A.T@np.linalg.pinv(S)@A, A.T@np.linalg.pinv(S))[0]
        add(f"gls-quad to {hs[top-1]}", R[:,idx]@Wt)
        A=np.vander(H2[1:top+1],3,increasing=True)
        Wt=np.linalg.lstsq(A, np.eye(top), rcond=None)[0][0]
        add(f"ols-quad no0 to {hs[top-1]}", R[:,1:top+1]@Wt)
print(scen, drv, "n", n, "true", Pt, "nP %.1f"%(n*Pt), "time %.0f"%(time.time()-t0))
for k,v in out.items():
    v=np.array(v); r=v[:,0]/Pt
    cov=np.mean((v[:,1]<=Pt)&(Pt<=v[:,2]))
    lw=np.median(np.log(np.maximum(v[:,2],1e-300)/np.maximum(v[:,1],1e-300)))
    print(f"  {k:24s} med {np.median(r):.3f} rmse {np.sqrt(np.mean((r-1)**2)):.3f} cover {cov:.2f} logw {lw:.2f}")
