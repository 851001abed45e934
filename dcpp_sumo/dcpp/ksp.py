"""K shortest loopless paths by sidetracks (Eppstein's heaps, made loopless Lawler/Yen-style).

One reverse Dijkstra from the target gives every node's distance to it and the shortest-path
tree. Every s–t walk is then the tree path with a sequence of *sidetracks* (edges off the
tree); a sidetrack (u, v) costs ``delta(u, v) = w(u, v) + dist[v] - dist[u] >= 0`` on top of
the walk it extends. Eppstein's heap H_T(v) holds the best sidetrack of every node on v's tree
path (persistent: it shares H_T of the next hop), so the sidetracks off a path come out of a
heap in cost order with a constant number of pushes each. Walks with loops are never
extended: a walk whose tree path runs back into the part it keeps is replaced by its cheapest
loopless continuation (A*, the tree's distances a consistent heuristic). So the loopless paths
come out in exact cost order, the same sequence as Yen's algorithm, for about the price of one
Dijkstra plus a little work per path. (Eppstein 1998, "Finding the k shortest paths"; Lawler
1972; Kurz & Mutzel 2016 for sidetracks made simple.)

The order is canonical: equal distances settle the smaller node first and keep the smaller
next hop, sidetracks of equal cost are ordered by their node ids, and heap entries of equal
cost by their walk's sidetracks. The paths are therefore a function of the weights and node
ids alone, not of the order in which a graph lists its edges: two builds of the same graph
give the same paths, ties included. Nodes must be orderable (strings, numbers).

Graphs are a networkx ``DiGraph`` (weights read from the edge attribute ``weight``) or a
:class:`Weighted`: plain dicts of weights both ways, which is what Phase I searches (no
conversion, no attribute look-ups in the hot loops). The reverse Dijkstra can be handed every
distance at once by a compiled search (:class:`Completion`): the enumeration then reads exact
distances where it needs them and converts only those.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable, Iterator, Mapping
from typing import NamedTuple, Protocol

import networkx as nx

MAX_POPS = 50_000
"""Walks examined at most before the enumeration gives up (a guard, never hit on road graphs)."""

_INF = math.inf


class Weighted(NamedTuple):
    """A directed graph as dicts of edge weights: ``succ[u][v]`` and ``pred[v][u]`` (the same
    edges both ways; every node has an entry in both)."""

    succ: Mapping
    pred: Mapping


def weighted(graph: nx.DiGraph | Weighted, weight: str = "weight") -> Weighted:
    """``graph`` as a :class:`Weighted` (a networkx graph is converted: O(edges))."""
    if isinstance(graph, Weighted):
        return graph
    # networkx's adjacency dicts: the fast path, read only
    succ = {u: {v: d[weight] for v, d in nbrs.items()} for u, nbrs in graph._succ.items()}
    pred = {v: {u: d[weight] for u, d in nbrs.items()} for v, nbrs in graph._pred.items()}
    return Weighted(succ, pred)


class Completion(Protocol):
    """Every node's distance to (or from) an origin at once, handed over in increasing
    distance: what :class:`LazyDijkstra` takes from a compiled search instead of settling on."""

    def distance(self, node) -> float:
        """The node's distance (infinite when it cannot be reached, or is no node)."""

    def take(self, into: dict, limit: float) -> float:
        """Put the nodes at most ``limit`` away into ``into`` (node → distance; those given
        before may be given again, with the same distance), and return the least distance of
        the nodes left (infinite when none is left)."""


class LazyDijkstra:
    """Distances from (or, ``reverse``, to) ``origin`` and next hops, settled lazily: only as
    far as a query needs. Of two nodes at the same distance the smaller is settled first, and
    of two equally short hops the one to the smaller node is kept.

    ``complete``: a function giving every node's distance at once (a :class:`Completion`;
    e.g. a compiled Dijkstra on the same weights), called once more than ``complete_after``
    nodes are settled: from then on, nodes are settled from it in increasing distance (as far
    as a query needs, as before), and the next hops of the nodes it settled are found when
    asked for (:meth:`hop`), by the same rule.
    """

    def __init__(
        self,
        graph: nx.DiGraph | Weighted,
        origin,
        weight: str = "weight",
        reverse: bool = False,
        complete: Callable[[], Completion] | None = None,
        complete_after: int = 0,
    ):
        adjacency = weighted(graph, weight)
        self._adjacent = adjacency.pred if reverse else adjacency.succ
        self._away = adjacency.succ if reverse else adjacency.pred
        self.dist: dict = {}  # settled nodes only
        self.nxt: dict = {}  # reverse: the next hop towards the origin; else the previous one
        self._best = {origin: 0.0}
        self._hop: dict = {}
        self._heap = [(0.0, origin)]
        self._origin = origin
        self._complete, self._complete_after = complete, complete_after
        self._rest: Completion | None = None  # once completed: what is left to settle
        self._radius = 0.0  # once completed: the radius

    @property
    def radius(self) -> float:
        """Every node not settled yet is at least this far from the origin."""
        if self._rest is not None:
            return self._radius
        return self._heap[0][0] if self._heap else _INF

    def settle(self, node, limit: float = _INF) -> bool:
        """Run until ``node`` is settled (True) or the radius passes ``limit`` (False)."""
        if self._rest is not None:
            return self._settle_rest(node, limit)
        heap, best, dist, nxt, hop = self._heap, self._best, self.dist, self.nxt, self._hop
        adjacent, pop, push = self._adjacent, heapq.heappop, heapq.heappush
        while node not in dist and heap and heap[0][0] <= limit:
            if self._complete is not None and len(dist) > self._complete_after:
                self._finish()
                return self._settle_rest(node, limit)
            d, v = pop(heap)
            if v in dist:
                continue
            dist[v] = d
            if v in hop:
                nxt[v] = hop[v]
            for u, w in adjacent[v].items():
                du = d + w
                bu = best.get(u, _INF)
                if du < bu:
                    best[u] = du
                    hop[u] = v
                    push(heap, (du, u))
                elif du == bu and u not in dist and v < hop[u]:
                    hop[u] = v  # as short: the smaller hop
        return node in dist

    def _finish(self) -> None:
        """Every distance from :attr:`_complete`: settled from it from now on."""
        self._rest = self._complete()
        self._complete = None
        self._radius = self._heap[0][0] if self._heap else _INF
        self._heap.clear()

    def _settle_rest(self, node, limit: float) -> bool:
        dist = self.dist
        if node in dist:
            return True
        rest = self._rest
        upto = rest.distance(node)
        if upto == limit == _INF and node is not _NEVER:
            return False  # it cannot be reached: nothing to settle for it
        upto = min(limit, upto)
        if upto >= self._radius:
            self._radius = rest.take(dist, upto)
        return node in dist

    def peek(self, node) -> float | None:
        """The node's distance when it is known without settling anything: settled, or (once
        completed) from the completion, infinite when it cannot be reached; else None."""
        found = self.dist.get(node)
        if found is None and self._rest is not None:
            return self._rest.distance(node)
        return found

    def hop(self, node):
        """The next hop of a settled node (towards the origin when ``reverse``)."""
        found = self.nxt.get(node)
        if found is None and node != self._origin:
            away = self._away[node]
            if len(away) == 1:  # the only way on (a settled node has one)
                found = next(iter(away))
            else:  # the shortest way on, of two as short the one to the smaller node
                get, best = self.dist.get, _INF
                for v, w in away.items():
                    dv = get(v)
                    if dv is not None:
                        dv += w
                        if dv < best or (dv == best and v < found):
                            best, found = dv, v
            self.nxt[node] = found
        return found

    def settle_within(self, limit: float) -> None:
        """Settle every node at most ``limit`` away; :attr:`radius` is then above it."""
        self.settle(_NEVER, limit)


_NEVER = object()
"""A node no graph has."""


class ReverseDijkstra(LazyDijkstra):
    """Distances to ``target`` and next hops towards it, settled lazily."""

    def __init__(
        self,
        graph: nx.DiGraph | Weighted,
        target,
        weight: str = "weight",
        complete: Callable[[], Completion] | None = None,
        complete_after: int = 0,
    ) -> None:
        super().__init__(graph, target, weight, True, complete, complete_after)


def reverse_dijkstra(
    graph: nx.DiGraph | Weighted, target, weight: str = "weight"
) -> tuple[dict, dict]:
    """Distance of every node to ``target`` and its next hop on a shortest path there."""
    tree = ReverseDijkstra(graph, target, weight)
    tree.settle_within(_INF)
    return tree.dist, {n: tree.hop(n) for n in tree.dist if n != target}


class _TreePaths:
    """Tree paths to the target, as tuples, memoised: every node's shares its tail's."""

    def __init__(self, tree: LazyDijkstra, target) -> None:
        self._hop, self._paths = tree.hop, {target: (target,)}
        self._dist, self._settle = tree.dist, tree.settle

    def __call__(self, node) -> tuple:
        paths = self._paths
        found = paths.get(node)
        if found is not None:
            return found
        if node not in self._dist:
            self._settle(node)  # the hops on from it need every node nearer settled
        chain, hop = [], self._hop
        while node not in paths:
            chain.append(node)
            node = hop(node)
        tail = paths[node]
        for node in reversed(chain):
            tail = (node, *tail)
            paths[node] = tail
        return tail


class _Detours:
    """The shortest path from a node to the target that avoids a set of nodes (A* on the
    tree's exact distances to the target, a consistent heuristic), run only as far as the
    enumeration needs (:class:`_Detour`), and remembered by the avoided nodes it met
    (``reason``): a search that failed reached only nodes whose every way on runs into those,
    so they are dead whenever they are avoided again; a path found is the answer again
    wherever they are avoided and the path is not."""

    def __init__(self, tree: LazyDijkstra, succ: Mapping, target) -> None:
        self._tree, self._succ, self._target = tree, succ, target
        self._dead: list[tuple[frozenset, set]] = []  # (reason, the nodes the search reached)
        self._found: dict = {}  # start -> [(reason, cost, nodes)]

    def __call__(self, start, banned: set) -> tuple[float, tuple] | _Detour | None:
        """A detour remembered (cost, nodes), None (none can exist), or a search to run."""
        for reason, cost, nodes in self._found.get(start, ()):
            if reason <= banned and banned.isdisjoint(nodes):
                return cost, nodes
        dead: set = set()
        reasons: set = set()
        for reason, reached in self._dead:
            if reason <= banned:
                if start in reached:
                    return None
                dead |= reached
                reasons |= reason
        return _Detour(self, start, banned, dead, reasons)

    def record(self, search: _Detour, found: tuple[float, tuple] | None) -> None:
        met = search.met | search.reasons if search.met_dead else search.met
        if found is None:
            self._dead.append((frozenset(met), search.closed))
        else:
            self._found.setdefault(search.start, []).append((frozenset(met), *found))


class _Detour:
    """One A* search of :class:`_Detours`, resumable: :meth:`run` stops once the cheapest
    detour left would cost more than a limit."""

    def __init__(self, owner: _Detours, start, banned: set, dead: set, reasons: set) -> None:
        self._owner, self.start, self._banned, self._dead = owner, start, banned, dead
        self.reasons = reasons
        self._cost = {start: 0.0}
        self._came: dict = {}
        self.closed: set = set()
        self.met: set = set()  # avoided nodes met
        self.met_dead = False  # whether nodes known dead were met
        self._heap = [(owner._tree.dist[start], start)]

    def run(self, limit: float) -> tuple[float, tuple] | float | None:
        """(cost, nodes) of the detour, None when there is none, or (not known yet: every
        detour costs more than ``limit``) the least it can cost. Each run closes a node at
        least, so a search resumed under the same key gets on."""
        owner = self._owner
        tree, succ, target = owner._tree, owner._succ, owner._target
        dist, pop, push, heap = tree.dist, heapq.heappop, heapq.heappush, self._heap
        cost, came, closed, banned, dead = (
            self._cost,
            self._came,
            self.closed,
            self._banned,
            self._dead,
        )
        settled = len(closed)
        while heap:
            if heap[0][0] > limit and len(closed) > settled:  # (one node at least per run)
                return heap[0][0]
            _, a = pop(heap)
            if a in closed:
                continue
            if a == target:
                nodes = [a]
                while a != self.start:
                    a = came[a]
                    nodes.append(a)
                found = (cost[target], tuple(reversed(nodes)))
                owner.record(self, found)
                return found
            closed.add(a)
            ca = cost[a]
            for b, w in succ[a].items():
                if b in closed:
                    continue
                if b in banned:
                    self.met.add(b)
                    continue
                if b in dead:
                    self.met_dead = True
                    continue
                db = dist.get(b)
                if db is None:
                    db = tree.peek(b)
                    if db is None:
                        db = dist[b] if tree.settle(b) else _INF
                    if db == _INF:
                        continue  # no way from b to the target at all
                cb = ca + w
                cost_b = cost.get(b, _INF)
                if cb < cost_b:
                    cost[b], came[b] = cb, a
                    push(heap, (cb + db, b))
                elif cb == cost_b and a < came[b]:
                    came[b] = a  # as short: the smaller predecessor
        owner.record(self, None)
        return None


def _insert(heap: tuple | None, node: tuple) -> tuple:
    """A persistent leftist heap with ``node`` added (nodes: key, rank, item, left, right)."""
    if heap is None:
        return node
    if node[0] < heap[0]:
        return (node[0], 1, node[2], heap, None)
    key, _, item, left, right = heap
    right = _insert(right, node)
    if left is None or left[1] < right[1]:
        left, right = right, left
    return (key, (right[1] if right is not None else 0) + 1, item, left, right)


class _Sidetracks:
    """Per node u, its sidetracks ``(delta, v, w, far, exact)`` sorted by ``delta = w + far -
    dist[u]`` and v, where ``far`` is ``dist[v]`` (``exact``: settled, or known from a completed
    tree, :meth:`LazyDijkstra.peek`) or, v not settled yet, a lower bound of it (the radius);
    sidetracks into nodes that cannot reach the target are left out; and Eppstein's heap H_T(u)
    of the best sidetrack of every node on u's tree path (items: u and that sidetrack), keyed
    ``(delta, u)``, persistent (it shares H_T of the next hop), both built when first asked
    for."""

    def __init__(self, tree: LazyDijkstra, succ: Mapping, target) -> None:
        self._tree, self._succ = tree, succ
        self._sorted: dict = {}
        self._heaps: dict = {target: None}

    def of(self, u) -> list:
        found = self._sorted.get(u)
        if found is None:
            succ = self._succ[u]
            if len(succ) == 1:  # its one move is the tree's (u is settled and not the target)
                found = self._sorted[u] = []
                return found
            tree = self._tree
            dist, on_tree, radius, peek = tree.dist, tree.hop(u), tree.radius, tree.peek
            base = dist[u]
            found = []
            for v, w in succ.items():
                if v == on_tree:
                    continue
                dv = dist.get(v)
                if dv is None:
                    dv = peek(v)  # known without settling it (a completed tree)
                    if dv is None:
                        found.append((w + radius - base, v, w, radius, False))
                        continue
                    if dv == _INF:
                        continue  # no way on from v
                found.append((w + dv - base, v, w, dv, True))
            found.sort()  # by delta, then v (unique)
            self._sorted[u] = found
        return found

    def heap(self, v) -> tuple | None:
        heaps = self._heaps
        if v in heaps:
            return heaps[v]
        chain, hop = [], self._tree.hop
        while v not in heaps:
            chain.append(v)
            v = hop(v)
        heap = heaps[v]
        for u in reversed(chain):
            best = self.of(u)
            if best:
                heap = _insert(heap, ((best[0][0], u), 1, (u, best[0]), None, None))
            heaps[u] = heap
        return heap


_HEAP, _CHAIN, _SIDE, _PENDING, _DETOUR, _SEARCH = range(6)


def shortest_simple_paths(
    graph: nx.DiGraph | Weighted,
    source,
    target,
    weight: str = "weight",
    max_ratio: float = _INF,
    complete: Callable[[], Completion] | None = None,
    complete_after: int = 0,
) -> Iterator[tuple[float, list]]:
    """Yield ``(cost, nodes)`` of the loopless source–target paths in increasing cost.

    A heap entry stands for the walks that begin with a loopless path's nodes up to u and a
    sidetrack (u, v), u on that path's tree part; its key, ``cost(path) + delta(u, v)``, is
    their cost when v's tree path avoids the kept nodes. The sidetracks off a path come out
    of the heap H_T where its tree part begins (each popped heap node pushes its two heap
    children and the next sidetrack of its u), so a popped walk costs O(1) pushes instead of
    one per sidetrack along the path. A walk whose v lies before u is dropped (no loopless
    path begins so); one whose tree path runs back into the kept nodes is replaced by the
    cheapest continuation from v that avoids them (:class:`_Detours`), pushed back under its
    true cost, and the sidetracks off that detour are pushed one by one. Every loopless path
    is reached from exactly one popped walk (Lawler's partition of Yen's algorithm), so they
    come out in Yen's order, and walks with loops are never extended.

    ``max_ratio`` ends the enumeration at the first path costing more than that many times the
    shortest. The reverse Dijkstra is settled lazily: a sidetrack into a node not settled yet
    waits in the heap under a lower bound of its cost until the search has to look at it;
    ``complete`` and ``complete_after`` finish it at once (:class:`LazyDijkstra`).

    Raises
    ------
    networkx.NetworkXNoPath
        When the target cannot be reached from the source.
    """
    adjacency = weighted(graph, weight)
    tree = ReverseDijkstra(adjacency, target, complete=complete, complete_after=complete_after)
    if not tree.settle(source):
        raise nx.NetworkXNoPath(f"no path from {source} to {target}")
    dist, succ = tree.dist, adjacency.succ
    tree_path = _TreePaths(tree, target)
    sidetracks = _Sidetracks(tree, succ, target)
    detours = _Detours(tree, succ, target)
    counter = itertools.count()
    pop, push = heapq.heappop, heapq.heappush
    # (key, the walk's sidetracks, tie, kind, path, item); a path: [nodes, positions (None
    # until a sidetrack off it is taken), cost, sidetracks, where its tree part begins]
    heap: list = []

    def walk(nodes: tuple, cost: float, tree_from: int, seq: tuple) -> list:
        """The loopless path [nodes, None, cost, sidetracks, tree_from] with its heap of
        sidetracks pushed. From ``tree_from`` on, ``nodes`` is a tree path."""
        path = [nodes, None, cost, seq, tree_from]
        first = sidetracks.heap(nodes[tree_from])
        if first is not None:
            u, (_, v, w, far, _) = first[2]
            key = (cost - dist[u] + w) + far
            push(heap, (key, (*seq, (u, v)), next(counter), _HEAP, path, first))
        return path

    def positions(path: list) -> dict:
        index = path[1]
        if index is None:
            nodes = path[0]
            index = path[1] = dict(zip(nodes, range(len(nodes)), strict=True))
        return index

    def sidetrack(path: list, u, v, w: float, cost: float, tag: tuple) -> list | None:
        """The path up to u, then v's tree path, when loopless (else a detour is pushed)."""
        nodes, tree_from = path[0], path[4]
        index = positions(path)
        at = index[u]
        if index.get(v, at + 1) <= at:
            return None  # v lies before u: every path beginning so has a loop
        if v not in dist:
            tree.settle(v)  # its distance was known (a completed tree): settled now
        rest = tree_path(v)
        merged = max(at + 1, tree_from)  # the path's nodes from here on: a tree path
        for x in rest:  # up to where v's tree path joins the path's tree part after u
            i = index.get(x)
            if i is not None:
                if i <= at:  # v's tree path runs back into the prefix: a detour from v
                    prefix = nodes[: at + 1]
                    detoured_from(prefix, cost - dist[v], detours(v, set(prefix)), tag)
                    return None
                if i >= merged:
                    break  # the rest is the path's own tail, after u
        return walk(nodes[: at + 1] + rest, cost, at + 1, tag)

    def detoured_from(prefix: tuple, base: float, detour, tag: tuple) -> None:
        """Push the detour (``base``: the prefix and the move to its start), or its search
        run as far as the next entry's key."""
        if isinstance(detour, _Detour):
            search = detour
            detour = search.run((heap[0][0] if heap else _INF) - base)
            if isinstance(detour, float):  # not known yet: back under the least it can cost
                item = (base, search)
                push(heap, (base + detour, tag, next(counter), _SEARCH, prefix, item))
                return
        if detour is not None:
            push(heap, (base + detour[0], tag, next(counter), _DETOUR, prefix, (base, detour[1])))

    def detoured(prefix: tuple, base: float, detour: tuple, cost: float, tag: tuple) -> tuple:
        """The prefix and the detour (up to where a tree path avoids both), with its
        sidetracks: off the detour one by one, then from the heap where the tree path begins."""
        banned, seen, m = set(prefix), set(), 0
        for m, x in enumerate(detour):  # noqa: B007 - m is used after the loop
            rest = tree_path(x)
            if banned.isdisjoint(rest) and seen.isdisjoint(rest):
                break
            seen.add(x)
        nodes = prefix + detour[:m] + tree_path(detour[m])
        path = walk(nodes, cost, len(prefix) + m, tag)
        index, end, radius, reached = positions(path), len(nodes), tree.radius, base
        for i in range(len(prefix), len(prefix) + m):
            u, on_path = nodes[i], nodes[i + 1]
            for v, w in succ[u].items():
                if v == on_path or index.get(v, end) <= i:
                    continue  # the path's own move, or back into it
                dv, t = dist.get(v), (*tag, (u, v))
                if dv is None:
                    dv = tree.peek(v)  # known without settling it (a completed tree)
                    if dv == _INF:
                        continue  # no way on from v
                if dv is not None:
                    push(heap, (reached + w + dv, t, next(counter), _SIDE, path, (u, v, w)))
                else:
                    item = (u, v, w, reached + w, radius)
                    push(heap, (reached + w + radius, t, next(counter), _PENDING, path, item))
            reached += succ[u][on_path]
        return nodes

    max_cost = max_ratio * dist[source] if dist[source] > 0 else _INF
    if dist[source] > max_cost:
        return
    first = walk(tree_path(source), dist[source], 0, ())
    yield dist[source], list(first[0])
    pops = 0
    while heap and pops < MAX_POPS:
        cost, tag, _, kind, path, item = pop(heap)
        if cost > max_cost:
            return
        if kind == _PENDING:  # v's distance is needed now; it is at least `radius`
            u, v, w, base, radius = item
            if tree.settle(v, limit=radius):
                push(heap, (base + dist[v], tag, next(counter), _SIDE, path, (u, v, w)))
            elif tree.radius < _INF:
                item = (u, v, w, base, tree.radius)
                push(heap, (base + tree.radius, tag, next(counter), _PENDING, path, item))
            continue
        if kind == _SEARCH:  # a detour's search, resumed
            base, search = item
            detoured_from(path, base, search, tag)
            continue
        pops += 1
        if kind == _DETOUR:
            yield cost, list(detoured(path, *item, cost, tag))
            continue
        if kind == _SIDE:  # one sidetrack, at its exact cost
            found = sidetrack(path, *item, cost, tag)
            if found is not None:
                yield cost, list(found[0])
            continue
        # every key of a sidetrack (u, v) off a path: (its cost - dist[u] + w) + dist[v], so
        # that one walk gets one cost whichever way it is reached
        seq, reached = path[3], path[2]
        if kind == _HEAP:  # a node of a heap H_T: its children, its u's best sidetrack
            for child in item[3:]:
                if child is not None:
                    u, (_, v, w, far, _) = child[2]
                    key = (reached - dist[u] + w) + far
                    push(heap, (key, (*seq, (u, v)), next(counter), _HEAP, path, child))
            u, r = item[2][0], 0
        else:  # _CHAIN: the r-th best sidetrack of u
            u, r = item
        options = sidetracks.of(u)
        if r + 1 < len(options):
            _, v, w, far, _ = options[r + 1]
            key = (reached - dist[u] + w) + far
            push(heap, (key, (*seq, (u, v)), next(counter), _CHAIN, path, (u, r + 1)))
        _, v, w, far, exact = options[r]
        if not exact:  # its cost was a lower bound: settle v first
            item = (u, v, w, reached - dist[u] + w, far)
            push(heap, (cost, tag, next(counter), _PENDING, path, item))
            continue
        found = sidetrack(path, u, v, w, cost, tag)
        if found is not None:
            yield cost, list(found[0])
