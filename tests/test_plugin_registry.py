"""Both plug-in registries (vlga.registry behind vlga.experts and vlga.backbones) fail loudly, in one line
naming the plug-in and its origin: a name claimed by two distributions, a plug-in that fails to import,
one that is not of the registry's base class."""

import pytest

from plugin_fixture import write_dist
from vlga import backbones, experts
from vlga.registry import RegistryError

KINDS = {"vlga.experts": (experts, "expert", "vlga.experts.Expert"),
         "vlga.backbones": (backbones, "backbone", "vlga.backbones.GeometryBackbone")}


@pytest.fixture(params=sorted(KINDS))
def group(request):
    return request.param


def test_two_distributions_claiming_one_name(site, group):
    registry, kind, _ = KINDS[group]
    write_dist(site, "alpha-plugins", f"[{group}]\nshared = alpha.mod:Thing\n")
    write_dist(site, "beta-plugins", f"[{group}]\nshared = beta.mod:Thing\n")
    with pytest.raises(RegistryError, match=f"{kind} 'shared' is claimed by two distributions: "
                                            "(.*alpha-plugins.*beta-plugins|.*beta-plugins.*alpha-plugins)"):
        registry.get("shared")


def test_plugin_that_fails_to_import_names_itself(site, group):
    registry, kind, _ = KINDS[group]
    write_dist(site, "broken-plugins", f"[{group}]\nbroken = vlga_no_such_module.x:Broken\n")
    with pytest.raises(RegistryError, match=f"{kind} plugin 'broken' from broken-plugins .*ModuleNotFoundError"):
        registry.get("broken")


def test_plugin_of_the_wrong_class(site, group):
    registry, _, base = KINDS[group]
    write_dist(site, "odd-plugins", f"[{group}]\nodd = collections:OrderedDict\n")
    with pytest.raises(RegistryError, match=f"not a subclass of {base}"):
        registry.get("odd")
