"""TensorDict-native modules for a policy over options and the per-option AIRL discriminator."""
from torchrl_oirl.keys import OptionKeys
from torchrl_oirl.modules.discriminator import OptionAIRLDiscriminator
from torchrl_oirl.modules.encoders import MiniGridConvEncoder, MLPEncoder
from torchrl_oirl.modules.factory import ConvMLPEncoder, make_option_actor_critic, observation_keys_for
from torchrl_oirl.modules.intra_option import CategoricalIntraOptionPolicy, GaussianIntraOptionPolicy, IntraOptionPolicy
from torchrl_oirl.modules.normalization import ObservationNormalizer
from torchrl_oirl.modules.option_actor import OptionActor
from torchrl_oirl.modules.option_posterior import OptionPosterior
from torchrl_oirl.modules.option_heads import (
    EpsilonGreedyOptionSelector,
    OptionCritic,
    OptionHeadNetwork,
    OptionSelector,
    SharedOptionTrunk,
    TerminationHead,
)

__all__ = [
    "MLPEncoder",
    "MiniGridConvEncoder",
    "ConvMLPEncoder",
    "OptionKeys",
    "OptionSelector",
    "EpsilonGreedyOptionSelector",
    "TerminationHead",
    "SharedOptionTrunk",
    "OptionCritic",
    "OptionHeadNetwork",
    "IntraOptionPolicy",
    "GaussianIntraOptionPolicy",
    "CategoricalIntraOptionPolicy",
    "OptionActor",
    "make_option_actor_critic",
    "OptionAIRLDiscriminator",
    "OptionPosterior",
    "ObservationNormalizer",
    "observation_keys_for",
]
