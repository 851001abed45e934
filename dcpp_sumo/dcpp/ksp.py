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
distances where it needs them and converts only those (:mod:`~dcpp_sumo.dcpp.lazy_dijkstra`).
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable, Iterator, Mapping

import networkx as nx

from dcpp_sumo.dcpp.lazy_dijkstra import (
    Completion,
    LazyDijkstra,
    ReverseDijkstra,
    Weighted,
    weighted,
)

MAX_POPS = 50_000
"""Walks examined at most before the enumeration gives up (a guard, never hit on road graphs)."""

_INF = math.inf
__all__ = ["Completion", "LazyDijkstra", "ReverseDijkstra", "Weighted", "shortest_simple_paths"]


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
    dist = tree.dist
    max_cost = max_ratio * dist[source] if dist[source] > 0 else _INF
    if dist[source] > max_cost:
        return
    enumeration = _Enumeration(tree, adjacency.succ, target)
    first = enumeration.walk(enumeration.tree_path(source), dist[source], 0, ())
    yield dist[source], list(first[0])
    yield from enumeration.paths(max_cost)


class _Enumeration:
    """The state of one enumeration of :func:`shortest_simple_paths`: the heap of walks and
    what it reads (the reverse tree, its paths, the sidetracks, the detours).

    A heap entry is ``(key, the walk's sidetracks, tie, kind, path, item)``; a path is
    ``[nodes, positions (None until a sidetrack off it is taken), cost, sidetracks, where its
    tree part begins]``.
    """

    def __init__(self, tree: LazyDijkstra, succ: Mapping, target) -> None:
        self.tree, self.dist, self.succ = tree, tree.dist, succ
        self.tree_path = _TreePaths(tree, target)
        self.sidetracks = _Sidetracks(tree, succ, target)
        self.detours = _Detours(tree, succ, target)
        self.counter = itertools.count()
        self.heap: list = []

    def walk(self, nodes: tuple, cost: float, tree_from: int, seq: tuple) -> list:
        """The loopless path [nodes, None, cost, sidetracks, tree_from] with its heap of
        sidetracks pushed. From ``tree_from`` on, ``nodes`` is a tree path."""
        path = [nodes, None, cost, seq, tree_from]
        first = self.sidetracks.heap(nodes[tree_from])
        if first is not None:
            u, (_, v, w, far, _) = first[2]
            key = (cost - self.dist[u] + w) + far
            heapq.heappush(self.heap, (key, (*seq, (u, v)), next(self.counter), _HEAP, path, first))
        return path

    @staticmethod
    def positions(path: list) -> dict:
        index = path[1]
        if index is None:
            nodes = path[0]
            index = path[1] = dict(zip(nodes, range(len(nodes)), strict=True))
        return index

    def sidetrack(self, path: list, u, v, w: float, cost: float, tag: tuple) -> list | None:
        """The path up to u, then v's tree path, when loopless (else a detour is pushed)."""
        nodes, tree_from = path[0], path[4]
        index = self.positions(path)
        at = index[u]
        if index.get(v, at + 1) <= at:
            return None  # v lies before u: every path beginning so has a loop
        if v not in self.dist:
            self.tree.settle(v)  # its distance was known (a completed tree): settled now
        rest = self.tree_path(v)
        merged = max(at + 1, tree_from)  # the path's nodes from here on: a tree path
        for x in rest:  # up to where v's tree path joins the path's tree part after u
            i = index.get(x)
            if i is not None:
                if i <= at:  # v's tree path runs back into the prefix: a detour from v
                    prefix = nodes[: at + 1]
                    base = cost - self.dist[v]
                    self.detoured_from(prefix, base, self.detours(v, set(prefix)), tag)
                    return None
                if i >= merged:
                    break  # the rest is the path's own tail, after u
        return self.walk(nodes[: at + 1] + rest, cost, at + 1, tag)

    def detoured_from(self, prefix: tuple, base: float, detour, tag: tuple) -> None:
        """Push the detour (``base``: the prefix and the move to its start), or its search
        run as far as the next entry's key."""
        heap, push = self.heap, heapq.heappush
        if isinstance(detour, _Detour):
            search = detour
            detour = search.run((heap[0][0] if heap else _INF) - base)
            if isinstance(detour, float):  # not known yet: back under the least it can cost
                item = (base, search)
                push(heap, (base + detour, tag, next(self.counter), _SEARCH, prefix, item))
                return
        if detour is not None:
            item = (base, detour[1])
            push(heap, (base + detour[0], tag, next(self.counter), _DETOUR, prefix, item))

    def detoured(self, prefix: tuple, base: float, detour: tuple, cost: float, tag: tuple) -> tuple:
        """The prefix and the detour (up to where a tree path avoids both), with its
        sidetracks: off the detour one by one, then from the heap where the tree path begins."""
        tree_path, heap, push, counter = self.tree_path, self.heap, heapq.heappush, self.counter
        banned, seen, m = set(prefix), set(), 0
        for m, x in enumerate(detour):  # noqa: B007 - m is used after the loop
            rest = tree_path(x)
            if banned.isdisjoint(rest) and seen.isdisjoint(rest):
                break
            seen.add(x)
        nodes = prefix + detour[:m] + tree_path(detour[m])
        path = self.walk(nodes, cost, len(prefix) + m, tag)
        index, end, radius, reached = self.positions(path), len(nodes), self.tree.radius, base
        dist, succ = self.dist, self.succ
        for i in range(len(prefix), len(prefix) + m):
            u, on_path = nodes[i], nodes[i + 1]
            for v, w in succ[u].items():
                if v == on_path or index.get(v, end) <= i:
                    continue  # the path's own move, or back into it
                dv, t = dist.get(v), (*tag, (u, v))
                if dv is None:
                    dv = self.tree.peek(v)  # known without settling it (a completed tree)
                    if dv == _INF:
                        continue  # no way on from v
                if dv is not None:
                    push(heap, (reached + w + dv, t, next(counter), _SIDE, path, (u, v, w)))
                else:
                    item = (u, v, w, reached + w, radius)
                    push(heap, (reached + w + radius, t, next(counter), _PENDING, path, item))
            reached += succ[u][on_path]
        return nodes

    def paths(self, max_cost: float) -> Iterator[tuple[float, list]]:
        """The paths after the first, in cost order up to ``max_cost``."""
        heap, pop, push, counter, tree = (
            self.heap,
            heapq.heappop,
            heapq.heappush,
            self.counter,
            self.tree,
        )
        dist = self.dist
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
                self.detoured_from(path, base, search, tag)
                continue
            pops += 1
            if kind == _DETOUR:
                yield cost, list(self.detoured(path, *item, cost, tag))
                continue
            if kind == _SIDE:  # one sidetrack, at its exact cost
                found = self.sidetrack(path, *item, cost, tag)
            else:
                found = self.off_heap(cost, tag, kind, path, item)
            if found is not None:
                yield cost, list(found[0])

    def off_heap(self, cost: float, tag: tuple, kind: int, path: list, item) -> list | None:
        """A popped entry of a sidetrack heap (``_HEAP``: a node of an H_T, ``_CHAIN``: the
        r-th best sidetrack of a node): its successors pushed, its sidetrack taken."""
        heap, push, counter, dist = self.heap, heapq.heappush, self.counter, self.dist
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
        options = self.sidetracks.of(u)
        if r + 1 < len(options):
            _, v, w, far, _ = options[r + 1]
            key = (reached - dist[u] + w) + far
            push(heap, (key, (*seq, (u, v)), next(counter), _CHAIN, path, (u, r + 1)))
        _, v, w, far, exact = options[r]
        if not exact:  # its cost was a lower bound: settle v first
            item = (u, v, w, reached - dist[u] + w, far)
            push(heap, (cost, tag, next(counter), _PENDING, path, item))
            return None
        return self.sidetrack(path, u, v, w, cost, tag)
